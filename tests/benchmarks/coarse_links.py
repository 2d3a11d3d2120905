"""Where the coarse step's error comes from (issue 21): one round of `coarse_register` from the
true trajectory (or the planar start), each registration link compared with the true relative
pose of its two sections, and the pose graph's section poses with the truth — by the graph as
the step solves it, and by the same graph with the links' information capped.

    .venv/bin/python tests/benchmarks/coarse_links.py --preset paper --seed 1 [--start planar]

Prints one JSON object: the links' errors (mean and RMS, along the walk and revisits) and the
sections' errors after the solve (RMS and worst, relative to the first section).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="sample")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--start", choices=("truth", "planar"), default="truth")
    args = parser.parse_args()

    from lasermap_cli.semirigid import coarse
    from lasermap_cli.semirigid.params import RefineParams
    from lasermap_cli.simulate import preset_config, simulate_survey
    from tests.semirigid.conftest import make_problem

    p = make_problem(simulate_survey(preset_config(args.preset, seed=args.seed)), seed=args.seed)
    poses = p.truth if args.start == "truth" else p.planar
    params = RefineParams(coarse=True, coarse_rounds=1)
    seen: dict[str, Any] = {}
    register = coarse.register_sections

    def capture(*a: Any) -> Any:
        seen["frames"], seen["walked"] = a[1], a[3]
        seen["out"] = register(*a)
        return seen["out"]

    coarse.register_sections = capture  # type: ignore[assignment]
    coarse.coarse_register(p.points_base, p.node, p.node_times, poses, params)
    frames, walked = seen["frames"], seen["walked"]
    solved, edges, _ = seen["out"]
    reps = coarse.section_representatives_by_time(p.node_times, params.coarse_section_s)
    true = coarse._planar(p.truth[reps])
    true[:, 2] = np.unwrap(true[:, 2])

    def link_errors(loop: bool) -> dict[str, float]:
        err = np.array(
            [
                coarse._between(coarse._between(true[e.a], true[e.b]), e.z)
                for e in edges
                if e.loop == loop
            ]
        ).reshape(-1, 3)
        return {
            "links": len(err),
            "xy_rms_mm": round(float(np.sqrt(np.mean(np.sum(err[:, :2] ** 2, axis=1)))) * 1e3, 2),
            "yaw_rms_deg": round(float(np.degrees(np.sqrt(np.mean(err[:, 2] ** 2)))), 3),
            "yaw_mean_deg": round(float(np.degrees(np.mean(err[:, 2]))), 3),
        }

    def section_errors(found: np.ndarray) -> dict[str, float]:
        rel = coarse._between(coarse._between(found[0], found), coarse._between(true[0], true))
        xy = np.hypot(rel[:, 0], rel[:, 1])
        return {
            "xy_rms_mm": round(float(np.sqrt(np.mean(xy**2))) * 1e3, 1),
            "xy_max_mm": round(float(xy.max()) * 1e3, 1),
            "yaw_rms_deg": round(float(np.degrees(np.sqrt(np.mean(rel[:, 2] ** 2)))), 3),
        }

    odometry = [
        coarse._odometry_edge(s, s + 1, frames[s], frames[s + 1], walked[s + 1] - walked[s], params)
        for s in range(len(frames) - 1)
    ]
    capped: dict[str, Any] = {}
    for sigma_m, sigma_deg in ((0.005, 0.1), (0.02, 0.5)):
        floor = np.diag([sigma_m**2, sigma_m**2, np.radians(sigma_deg) ** 2])
        links = [
            coarse.Edge(
                e.a, e.b, e.z, np.linalg.inv(np.linalg.inv(e.info + 1e-9 * np.eye(3)) + floor)
            )
            for e in edges
        ]
        found, _ = coarse.solve_pose_graph(frames, odometry + links, robust_c=params.robust_c)
        capped[f"{sigma_m * 1e3:g} mm, {sigma_deg:g} deg"] = section_errors(found)
    print(
        json.dumps(
            {
                "preset": args.preset,
                "seed": args.seed,
                "start": args.start,
                "links_along_the_walk": link_errors(False),
                "links_revisits": link_errors(True),
                "sections_in": section_errors(frames),
                "sections_solved": section_errors(solved),
                "sections_solved_information_capped": capped,
            }
        )
    )


if __name__ == "__main__":
    main()
