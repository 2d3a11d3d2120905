"""slam2d accuracy over many simulated walks: how often the issue's target holds, not only on one.

Simulates the preset (default ``sample``) for each seed (the 3D scanner reduced to a token,
slam2d does not read it), runs `run_slam2d` and reports, per seed, the translational ATE RMSE
and maximum and the yaw RMSE of the profiler (aligned by the first pose), before and after loop
closure; then how many seeds meet the target (ATE ≤ 3 cm, yaw ≤ 0.5°) and the median. Seeds run
in parallel processes (``--workers``); ``--set key=value`` changes a `Slam2dParams` default (to
judge a change over many walks, not one); ``--until T`` keeps only the first T seconds of each
walk (the paper preset's tour reaches its long corridor at 28–31 s). Writes
tests/benchmarks/results/slam2d_seeds.json (with ``--set``, ``--until`` or another preset: a
name that says so).

    .venv/bin/python tests/benchmarks/bench_slam2d_seeds.py [--preset sample] [--seeds 0-9] [--workers 2] [--set key=value] [--until T]

The corridor of the paper survey, 10 walks: ``--preset paper --seeds 0-9 --until 45``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from bench_slam2d import _errors, simulate_profiler  # run as a script: this folder is on sys.path

RESULTS = Path(__file__).resolve().parent / "results" / "slam2d_seeds.json"
ATE_TARGET_M = 0.03
YAW_TARGET_DEG = 0.5
LOST_M = 0.5  # a walk whose error ever exceeds this has lost track somewhere


def _seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out.extend(range(int(lo), int(hi or lo) + 1))
    return out


def _false_accepts(poses: np.ndarray, gt: np.ndarray, matched: list[bool]) -> int:
    """Matched scans whose tracked step (from the previous scan, in its frame) differs from the
    true step by more than 3 cm or 1°: a match the check accepted that was wrong."""
    count = 0
    for k in range(1, len(poses)):
        if not matched[k]:
            continue
        steps = []
        for a, b in ((poses[k - 1], poses[k]), (gt[k - 1], gt[k])):
            c, s = np.cos(-a[2]), np.sin(-a[2])
            d = b[:2] - a[:2]
            steps.append(np.array([c * d[0] - s * d[1], s * d[0] + c * d[1], b[2] - a[2]]))
        e = steps[0] - steps[1]
        e[2] = (e[2] + np.pi) % (2 * np.pi) - np.pi
        count += bool(np.hypot(e[0], e[1]) > 0.03 or abs(e[2]) > np.radians(1.0))
    return count


def _one(preset: str, seed: int, overrides: dict[str, Any], until: float | None) -> dict[str, Any]:
    from lasermap_cli.slam2d import profiler_start_pose, run_slam2d
    from lasermap_cli.slam2d.slam import Slam2dParams

    survey, T_bp, gt = simulate_profiler(preset, seed)
    scans = survey.profiler_scans
    if until is not None:
        stamps = np.array([s.stamp for s in scans])
        keep = int(np.searchsorted(stamps - stamps[0], until, side="right"))
        scans, gt = scans[:keep], gt[:keep]
    started = time.perf_counter()
    res = run_slam2d(scans, Slam2dParams(**overrides), initial_pose=profiler_start_pose(T_bp))
    wall = time.perf_counter() - started
    after = _errors(res.poses, gt)
    false_accepts = _false_accepts(res.poses_odometry, gt, [st.matched for st in res.status])
    return {
        "seed": seed,
        "scans": len(scans),
        "matched": int(sum(s.matched for s in res.status)),
        "unmatched_share": round(res.unmatched_share, 4),
        "verdict": res.verdict,
        # matched scans whose step from the previous scan is off the truth's by > 3 cm or > 1°
        "false_accepts": false_accepts,
        "false_accept_rate": round(false_accepts / max(1, len(scans)), 5),
        "loop_closures": len(res.loops),
        "scans_per_s": round(len(scans) / wall, 1),
        "accuracy_odometry": _errors(res.poses_odometry, gt),
        "accuracy": after,
        "meets_target": after["ate_rmse_m"] <= ATE_TARGET_M
        and after["yaw_rmse_deg"] <= YAW_TARGET_DEG,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="sample")
    parser.add_argument("--seeds", default="0-9", help="e.g. 0-9 or 0,3,11")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument(
        "--until", type=float, default=None, help="only the first T seconds of each walk"
    )
    args = parser.parse_args()
    seeds = _seeds(args.seeds)
    from lasermap_cli.slam2d.slam import Slam2dParams

    if any("=" not in item for item in args.set):
        parser.error("--set takes KEY=VALUE")
    overrides = {k: yaml.safe_load(v) for k, v in (item.split("=", 1) for item in args.set)}
    unknown = sorted(set(overrides) - set(Slam2dParams.__dataclass_fields__))
    if unknown:
        parser.error(f"unknown slam2d parameter(s): {', '.join(unknown)}")
    started = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(1, args.workers)) as pool:
        runs = list(
            pool.map(
                _one,
                [args.preset] * len(seeds),
                seeds,
                [overrides] * len(seeds),
                [args.until] * len(seeds),
            )
        )
    ate = np.array([r["accuracy"]["ate_rmse_m"] for r in runs])
    result: dict[str, Any] = {
        "stage": "slam2d",
        "preset": args.preset,
        "seeds": seeds,
        "overrides": overrides,
        "until_s": args.until,
        "target": {"ate_rmse_m": ATE_TARGET_M, "yaw_rmse_deg": YAW_TARGET_DEG},
        "meet_target": int(sum(r["meets_target"] for r in runs)),
        "ate_rmse_median_m": round(float(np.median(ate)), 4),
        "ate_rmse_worst_m": round(float(ate.max()), 4),
        "lost_track": int(sum(r["accuracy"]["ate_max_m"] > LOST_M for r in runs)),
        "scans_per_s_min": min(r["scans_per_s"] for r in runs),
        "scans_per_s_median": round(float(np.median([r["scans_per_s"] for r in runs])), 1),
        "false_accept_rate": round(
            sum(r["false_accepts"] for r in runs) / max(1, sum(r["scans"] for r in runs)), 5
        ),
        "unmatched_share_max": max(r["unmatched_share"] for r in runs),
        "wall_s": round(time.perf_counter() - started, 1),
        "runs": runs,
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
        },
    }
    name = RESULTS.stem + ("" if args.preset == "sample" else f"_{args.preset}")
    name += "".join(f"_{k}-{v}" for k, v in overrides.items())
    name += "" if args.until is None else f"_until-{args.until:g}s"
    out = RESULTS.with_name(f"{name}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: v for k, v in result.items() if k != "runs"}, indent=2))
    for r in runs:
        a = r["accuracy"]
        print(
            f"seed {r['seed']:3d}: ATE {a['ate_rmse_m'] * 100:6.1f} cm (max {a['ate_max_m'] * 100:6.1f}), "
            f"yaw {a['yaw_rmse_deg']:.2f}°, unmatched {r['unmatched_share'] * 100:.1f} %, "
            f"{r['false_accepts']} false accepts, {r['scans_per_s']:.0f} scans/s, "
            f"{'ok' if r['meets_target'] else 'MISSES'}"
        )


if __name__ == "__main__":
    main()
