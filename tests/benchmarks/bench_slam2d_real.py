"""slam2d on the real CARMEN logs: planar ATE against the logs' reference poses.

For each log of ``../shared/data/carmen`` (Freiburg building 079, Intel Research Lab, ACES;
"corrected" logs whose laser pose fields are the reference), reads the front laser through
`open_log` (as `lasermap slam2d` does: laser only, the reference never reaches the SLAM), runs
`run_slam2d` with the default parameters (``--set key=value`` changes one, to judge a change on
all logs) in a fresh process per log (so that the peak RSS is the log's) and reports the ATE
after the SE(2) Umeyama alignment over all scans (RMSE, median, max), the yaw RMSE, the
unmatched share, the verdict of the result (`Slam2dResult.verdict`, `lost_track`), loops, scans/s,
peak RSS, and the map's agreement with itself where the walk came back (`revisit_consistency`,
for the SLAM's poses and for the reference's: the reference is itself a SLAM result). Writes tests/benchmarks/results/slam2d_real.json (with ``--first`` or ``--set``: a
name that says so).

    .venv/bin/python tests/benchmarks/bench_slam2d_real.py [--logs freiburg-079,intel,aces] \
        [--first N] [--set key=value] [--data ../shared/data/carmen]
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

import yaml

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data" / "carmen"
RESULTS = Path(__file__).resolve().parent / "results" / "slam2d_real.json"
LOGS = ("freiburg-079", "intel", "aces")
TARGETS_M = {"freiburg-079": 0.05, "intel": 0.10, "aces": 0.10}


def _peak_rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def revisit_consistency(
    scans: list[Any], poses: Any, *, min_gap_s: float = 60.0, samples: int = 300, seed: int = 0
) -> dict[str, float]:
    """How well the map agrees with itself where the walk came back: for ``samples`` scans
    (seeded draw), each return within 10 m to the nearest return of the scans taken at least
    ``min_gap_s`` earlier or later (within 0.5 m), placed by ``poses``; the median over scans of
    the median distance and the mean share within 5 cm. A reference that is itself a SLAM
    result (the corrected CARMEN logs) gets the same number: where the two are alike, an ATE
    against it cannot tell which is right."""
    import numpy as np
    from scipy.spatial import cKDTree

    world, times = [], []
    for s, (x, y, yaw) in zip(scans, poses, strict=True):
        r = np.asarray(s.ranges, np.float64)
        a = s.angle_min + s.angle_increment * np.arange(len(r))
        ok = np.isfinite(r) & (r > s.range_min) & (r < min(s.range_max, 10.0))
        world.append(
            np.column_stack([x + r[ok] * np.cos(yaw + a[ok]), y + r[ok] * np.sin(yaw + a[ok])])
        )
        times.append(np.full(int(ok.sum()), s.stamp))
    pts, t = np.concatenate(world), np.concatenate(times)
    tree = cKDTree(pts)
    rng = np.random.default_rng(seed)
    medians, shares = [], []
    for i in rng.choice(len(scans), min(samples, len(scans)), replace=False):
        q = world[i]
        if len(q) == 0:
            continue
        dist, idx = tree.query(q, k=64, distance_upper_bound=0.5)
        found = np.isfinite(dist)
        far = np.zeros_like(found)
        far[found] = np.abs(t[idx[found]] - scans[i].stamp) >= min_gap_s
        nearest = np.where(far, dist, np.inf).min(axis=1)
        nearest = nearest[np.isfinite(nearest)]
        if len(nearest) >= 20:
            medians.append(float(np.median(nearest)))
            shares.append(float(np.mean(nearest < 0.05)))
    return {
        "median_m": round(float(np.median(medians)), 4) if medians else float("nan"),
        "within_5cm": round(float(np.mean(shares)), 4) if shares else float("nan"),
        "scans": len(medians),
    }


def run_log(path: Path, first: int | None, overrides: dict[str, Any]) -> dict[str, Any]:
    """One log: read, track, compare with the reference."""
    import numpy as np

    from lasermap_cli.geometry.planar import planar_errors
    from lasermap_cli.io.carmen import read_carmen
    from lasermap_cli.io.logs import detect_topics, open_log
    from lasermap_cli.slam2d import run_slam2d
    from lasermap_cli.slam2d.slam import Slam2dParams

    t0 = time.perf_counter()
    with open_log(path) as log:
        topic = detect_topics(log, require_scanner=False).profiler
        assert topic is not None
        scans = list(log.scans(topic))[:first]
    read_s = time.perf_counter() - t0
    reference = read_carmen(path).lasers[topic].reference
    assert reference is not None
    reference = reference[: len(scans)]
    t0 = time.perf_counter()
    c0 = time.process_time()
    res = run_slam2d(scans, Slam2dParams(**overrides))
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    errors = planar_errors(res.poses, reference)
    errors_tracked = planar_errors(res.poses_odometry, reference)
    matched = int(sum(s.matched for s in res.status))
    peak_rss = _peak_rss_mb()  # the read and the SLAM's (before the consistency's KD-trees)
    return {
        "log": path.name,
        "scans": len(scans),
        "beams": len(scans[0].ranges),
        "median_scan_interval_s": round(float(np.median(np.diff([s.stamp for s in scans]))), 3),
        "matched": matched,
        "unmatched_share": round(1 - matched / len(scans), 4),
        "lost_track": res.lost_track,
        "verdict": res.verdict,
        "unmatched_stretches": len(res.unmatched_stretches),
        "longest_unmatched_scans": max((u.scans for u in res.unmatched_stretches), default=0),
        "correlative_searches": res.correlative_searches,
        "loop_closures": len(res.loops),
        "loop_candidates": res.loop_candidates,
        "accuracy": errors.to_dict(),
        "accuracy_before_loop_closure": errors_tracked.to_dict(),
        "revisit_consistency": revisit_consistency(scans, res.poses),
        "revisit_consistency_reference": revisit_consistency(scans, reference),
        "read_s": round(read_s, 2),
        "slam_wall_s": round(wall, 2),
        "slam_cpu_s": round(cpu, 2),
        "scans_per_s": round(len(scans) / wall, 1),
        "peak_rss_mb": round(peak_rss, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--logs", default=",".join(LOGS))
    parser.add_argument("--first", type=int, default=None, help="only the first N scans")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--data", type=Path, default=DATA)
    args = parser.parse_args()
    from lasermap_cli.slam2d.slam import Slam2dParams

    overrides = {k: yaml.safe_load(v) for k, v in (item.split("=", 1) for item in args.set)}
    unknown = sorted(set(overrides) - set(Slam2dParams.__dataclass_fields__))
    if unknown:
        parser.error(f"unknown slam2d parameter(s): {', '.join(unknown)}")
    names = [n.strip() for n in args.logs.split(",") if n.strip()]
    paths = [args.data / f"{n}-corrected.log.gz" for n in names]
    if missing := [str(p) for p in paths if not p.is_file()]:
        parser.error(f"missing log(s): {', '.join(missing)}")
    runs = []
    for path in paths:  # one fresh process per log: its own peak RSS, one core
        with ProcessPoolExecutor(max_workers=1) as pool:
            runs.append(pool.submit(run_log, path, args.first, overrides).result())
        r = runs[-1]
        a = r["accuracy"]
        print(
            f"{r['log']:32s} ATE {a['ate_rmse_m'] * 100:6.2f} cm (median "
            f"{a['ate_median_m'] * 100:.2f}, max {a['ate_max_m'] * 100:6.1f}), yaw "
            f"{a['yaw_rmse_deg']:.2f}°, unmatched {r['unmatched_share'] * 100:.1f} %, "
            f"{r['loop_closures']} loops, {r['scans_per_s']:.0f} scans/s, "
            f"{r['peak_rss_mb']:.0f} MB{', LOST' if r['lost_track'] else ''}; revisits "
            f"{r['revisit_consistency']['median_m'] * 1000:.1f} mm (reference "
            f"{r['revisit_consistency_reference']['median_m'] * 1000:.1f} mm)",
            flush=True,
        )
    result = {
        "stage": "slam2d",
        "data": str(args.data),
        "first": args.first,
        "overrides": overrides,
        "targets_ate_rmse_m": TARGETS_M,
        "meet_target": {
            r["log"]: r["accuracy"]["ate_rmse_m"] <= TARGETS_M[n]
            for n, r in zip(names, runs, strict=True)
            if n in TARGETS_M
        },
        "runs": runs,
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
        },
    }
    name = RESULTS.stem + ("" if args.first is None else f"_first{args.first}")
    name += "".join(f"_{k}-{v}" for k, v in overrides.items())
    if names != list(LOGS):
        name += "_" + "-".join(names)
    out = RESULTS.with_name(f"{name}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"→ {out}")


if __name__ == "__main__":
    main()
