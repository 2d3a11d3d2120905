"""Refine against injected drift (issue 21): the planar start of tests/semirigid with a smooth
error growing along the walk (up to 0.5 m along the corridor, 2° of yaw, 5 cm lateral), handed
to `refine_trajectory`; figures against ground truth per seed: the final cloud's inlier RMS to
the true scene (points within 0.3 m), the same with the true trajectory, 6-DoF ATE and rotation
RMSE (SE(3) Umeyama, as `lasermap evaluate`), wall time. Prints one JSON line per seed (and
writes them to ``--out``); tests/benchmarks/results/refine_drift.json keeps the figures that
configs/refine.yaml quotes (coarse step off and on, loop and loop-free walks, several seeds).

    .venv/bin/python tests/benchmarks/bench_refine_drift.py --preset sample --seeds 1 2 3 \\
        [--set section_iterations=0] [--out results/refine_drift.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))


def _value(text: str) -> object:
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return {"true": True, "false": False, "null": None}.get(text, text)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="sample")
    parser.add_argument("--route", default=None)
    parser.add_argument("--duration", type=float, default=None)
    parser.add_argument("--beams", type=int, default=None, help="scanner beams per line")
    parser.add_argument("--rate", type=float, default=None, help="scanner lines per second")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--along", type=float, default=0.5)
    parser.add_argument("--yaw", type=float, default=2.0)
    parser.add_argument("--lateral", type=float, default=0.05)
    parser.add_argument(
        "--drift",
        choices=("independent", "integrated"),
        default="independent",
        help="how the error enters (tests/semirigid/conftest.inject_drift): a shift and a "
        "heading error apart (the rig seems to crab) or in the relative motion (a scan matcher's)",
    )
    parser.add_argument("--set", action="append", default=[], help="a RefineParams field=value")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()

    from lasermap_cli.semirigid import RefineParams, refine_trajectory
    from lasermap_cli.simulate import preset_config, simulate_survey
    from tests.semirigid.conftest import inject_drift, make_problem

    overrides = {k: _value(v) for k, v in (s.split("=", 1) for s in args.set)}
    params = RefineParams(**overrides)  # type: ignore[arg-type]
    rows = []
    for seed in args.seeds:
        survey = simulate_survey(
            preset_config(
                args.preset,
                seed=seed,
                route=args.route,
                duration=args.duration,
                scanner_beams=args.beams,
                scanner_slice_rate=args.rate,
            )
        )
        p = make_problem(survey, seed=seed)
        start = inject_drift(
            p.planar,
            seed=seed,
            along_m=args.along,
            yaw_deg=args.yaw,
            lateral_m=args.lateral,
            model=args.drift,
        )
        t0 = time.perf_counter()
        result = refine_trajectory(p.points_base, p.times, p.node, p.node_times, start, params)
        wall = time.perf_counter() - t0
        ate_in, rot_in = p.ate(start)
        ate, rot = p.ate(result.poses)
        sec = result.coarse.as_dict() if result.coarse is not None else None
        coarse_ate = (
            None if result.coarse is None else round(p.ate(result.coarse.poses)[0] * 1e3, 1)
        )
        row = {
            "preset": args.preset,
            "route": args.route,
            "duration": args.duration,
            "beams": args.beams,
            "rate": args.rate,
            "seed": seed,
            "drift": args.drift,
            "params": overrides,
            "rms_truth_mm": round(p.surface_rms(p.truth) * 1e3, 2),
            "rms_start_mm": round(p.surface_rms(start) * 1e3, 2),
            "rms_mm": round(p.surface_rms(result.poses) * 1e3, 2),
            "ate_start_mm": round(ate_in * 1e3, 1),
            "ate_coarse_mm": coarse_ate,
            "ate_mm": round(ate * 1e3, 1),
            "rot_start_deg": round(rot_in, 3),
            "rot_deg": round(rot, 3),
            "wall_s": round(wall, 1),
            "loop_links": None if sec is None else sec["loop_links"],
            "links": None if sec is None else len(sec["links"]),
            "candidates": None if sec is None else sec["candidates"],
            "coarse_s": None if sec is None else sec["wall_s"],
            "max_moved_m": None if sec is None else sec["max_moved_m"],
            "iterations": [
                (it.stage, round(it.rms_m * 1e3, 1), round(it.max_step_m, 4))
                for it in result.iterations
            ],
        }
        rows.append(row)
        print(json.dumps(row), flush=True)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text("\n".join(json.dumps(r) for r in rows) + "\n")


if __name__ == "__main__":
    main()
