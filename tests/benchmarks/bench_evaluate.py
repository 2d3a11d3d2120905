"""Evaluation and report benchmark at the paper's size: 185 s trajectory, ≈14.5 M point clouds.

Builds a synthetic survey output with known errors (the room of tests/evaluate/synthetic.py,
trajectories at 20 Hz with 2 cm noise, two LAZ clouds of ``--points`` points with 1 and 2 cm
noise), then times, each in a fresh subprocess so the peak RSS is its own:
``evaluate_survey`` (500 k-point subsample) and ``write_report_html``. Writes
tests/benchmarks/results/evaluate.json.

    .venv/bin/python tests/benchmarks/bench_evaluate.py [--points 14500000]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
RESULTS = Path(__file__).resolve().parent / "results" / "evaluate.json"


def _build(folder: Path, points: int) -> dict[str, Any]:
    sys.path.insert(0, str(ROOT))
    import numpy as np
    from scipy.spatial.transform import Rotation

    from lasermap_cli.cloud import Cloud
    from lasermap_cli.geometry.se3 import invert, transform_points
    from lasermap_cli.geometry.trajectory import Trajectory
    from lasermap_cli.io.clouds import write_cloud
    from lasermap_cli.io.trajectories import write_tum
    from tests.evaluate import synthetic

    synthetic.write_ground_truth(folder / "gt")
    out = folder / "out"
    out.mkdir(parents=True)
    # 185 s: the loop walked 4.6 times, at 400 Hz ground truth
    t = np.arange(0.0, 185.0, 1.0 / 400.0)
    phase = 2 * np.pi * t / 40.0
    xyz = np.column_stack(
        [
            -1.0 + 5.0 * np.cos(phase),
            3.5 * np.sin(phase),
            1.3 + 0.0125 * np.sin(2 * np.pi * 1.9 * t),
        ]
    )
    heading = np.arctan2(3.5 * np.cos(phase), -5.0 * np.sin(phase))
    truth = Trajectory(synthetic.T0 + t, Rotation.from_euler("z", heading[:, None]), xyz)
    write_tum(folder / "gt" / "gt_trajectory.tum", truth)
    rng = np.random.default_rng(0)
    times = truth.times[20:-20:20]
    T_world_map = truth.matrices()[0]
    T = invert(T_world_map) @ truth.interpolate_matrices(times)
    T[:, :3, 3] += rng.normal(0.0, 0.02, (len(times), 3))
    write_tum(out / "trajectory.tum", Trajectory.from_matrices(times, T))
    T[:, 2, 3] = 0.0
    write_tum(out / "trajectory_2d.tum", Trajectory.from_matrices(times, T))
    vertices, triangles = synthetic.scene_mesh()
    t0 = time.perf_counter()
    for name, sigma, seed in (("cloud.laz", 0.01, 1), ("cloud_unwound.laz", 0.02, 2)):
        world = synthetic.sample_surface(vertices, triangles, points, sigma, seed)
        write_cloud(
            out / name, Cloud.from_xyz(transform_points(invert(T_world_map), world)), fields=()
        )
        del world
    return {"poses": len(times), "points": points, "build_s": round(time.perf_counter() - t0, 1)}


def _child(task: str, out: str, gt: str) -> dict[str, Any]:
    sys.path.insert(0, str(ROOT))
    from lasermap_cli.report import peak_rss_mb

    t0 = time.perf_counter()
    if task == "build":
        return _build(Path(out).parent, int(gt))
    if task == "evaluate":
        from lasermap_cli.evaluate import evaluate_survey, write_evaluation

        result = evaluate_survey(out, gt)
        write_evaluation(out, result)
        figures = {
            "ate_rmse_m": result["trajectories"]["trajectory.tum"]["umeyama"]["ape"][
                "translation_m"
            ]["rmse"],
            "cloud_rms_m": result["clouds"]["cloud.laz"]["rms_m"],
            "cloud_within_2cm": result["clouds"]["cloud.laz"]["within_0.02m"],
        }
    else:
        from lasermap_cli.report_html import write_report_html

        write_report_html(out)
        figures = {}
    return {
        "stage": task,
        "wall_s": round(time.perf_counter() - t0, 2),
        "peak_rss_mb": round(peak_rss_mb(), 1),
        **figures,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=14_500_000)
    parser.add_argument("--child", nargs=3, metavar=("TASK", "OUT", "GT"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(_child(*args.child)))
        return
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        # the build runs in its own process too: a child inherits its parent's peak RSS
        proc = subprocess.run(
            [sys.executable, __file__, "--child", "build", str(folder / "out"), str(args.points)],
            check=True,
            capture_output=True,
            text=True,
        )
        built = json.loads(proc.stdout.strip().splitlines()[-1])
        runs = []
        for task in ("evaluate", "report"):
            proc = subprocess.run(
                [
                    sys.executable,
                    __file__,
                    "--child",
                    task,
                    str(folder / "out"),
                    str(folder / "gt"),
                ],
                check=True,
                capture_output=True,
                text=True,
            )
            runs.append({**json.loads(proc.stdout.strip().splitlines()[-1]), "points": args.points})
            print(runs[-1])
    document = {
        "benchmark": "evaluate",
        "built": built,
        "runs": runs,
        "machine": {
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
        },
        "command": f".venv/bin/python tests/benchmarks/bench_evaluate.py --points {args.points}",
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(document, indent=2) + "\n")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
