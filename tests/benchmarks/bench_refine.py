"""Semi-rigid refinement benchmark on the paper-sized survey (≈19,350 slices, ≈14.5 M points).

Start: the planar trajectory (gt x, y, yaw with a slam2d-like smooth error, z constant, roll =
pitch = 0) and the true rig, as in tests/semirigid. Figures: wall time per outer iteration and in
total, peak RSS, pairs/links, and accuracy against ground truth (surface RMS of static structure
on a 1/20 sample, trajectory and rotation RMSE), in the gt frame after the SE(3) Umeyama alignment
`lasermap evaluate` makes. Writes tests/benchmarks/results/refine.json.

    .venv/bin/python tests/benchmarks/bench_refine.py [--preset paper] [--seed 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results" / "refine.json"
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--seed", type=int, default=3)
    args = parser.parse_args()
    import logging

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    logging.getLogger("lasermap_cli.semirigid").setLevel(logging.DEBUG)

    from lasermap_cli.report import peak_rss_mb
    from lasermap_cli.semirigid import RefineParams, refine_trajectory
    from lasermap_cli.simulate import preset_config, simulate_survey
    from tests.semirigid.conftest import make_problem

    t0 = time.perf_counter()
    problem = make_problem(simulate_survey(preset_config(args.preset, seed=args.seed)))
    simulate_s = time.perf_counter() - t0
    rss_before = peak_rss_mb()
    t0 = time.perf_counter()
    result = refine_trajectory(
        problem.points_base,
        problem.times,
        problem.node,
        problem.node_times,
        problem.planar,
        RefineParams(),
    )
    wall = time.perf_counter() - t0
    peak = peak_rss_mb()
    ate_before, rot_before = problem.ate(problem.planar)
    ate_after, rot_after = problem.ate(result.poses)
    figures = {
        "stage": "refine",
        "preset": args.preset,
        "seed": args.seed,
        "slices": len(problem.node_times),
        "points": len(problem.times),
        "points_semirigid": result.points_semirigid,
        "wall_s": round(wall, 2),
        "iterations": [
            {k: (round(v, 5) if isinstance(v, float) else v) for k, v in it.as_dict().items()}
            for it in result.iterations
        ],
        "wall_per_iteration_s": [round(it.wall_s, 2) for it in result.iterations],
        "setup_s": round(wall - sum(it.wall_s for it in result.iterations), 2),
        "peak_rss_mb": round(peak, 1),
        "peak_rss_before_refine_mb": round(rss_before, 1),
        "simulate_s": round(simulate_s, 1),
        "accuracy": {
            "surface_rms_before_m": round(problem.surface_rms(problem.planar, step=20), 5),
            "surface_rms_after_m": round(problem.surface_rms(result.poses, step=20), 5),
            "surface_rms_gt_poses_m": round(problem.surface_rms(problem.truth, step=20), 5),
            "ate_before_m": round(ate_before, 5),
            "ate_after_m": round(ate_after, 5),
            "rotation_rmse_before_deg": round(rot_before, 4),
            "rotation_rmse_after_deg": round(rot_after, 4),
        },
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(figures, indent=2) + "\n")
    print(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()
