"""slam2d tracking error over time on a simulated log: where and how tracking goes wrong.

Runs `run_slam2d` on the profiler scans of LOG (optionally only the first ``--until`` seconds,
with ``--set key=value`` overrides of configs/slam2d.yaml) and prints the translational error
of base_link against gt_trajectory.tum beside the log (no alignment: the simulator's world
frame starts at the first pose), overall and per time window; ``--detail T0 T1`` lists every
other scan in that window with the true and estimated velocity and the match figures. This is
how the corridor failure of the paper survey (issue 3) was found:

    .venv/bin/python tests/benchmarks/slam2d_track.py DIR/survey.bag --until 34 --detail 29.3 31.2
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml


def _value(text: str) -> Any:
    return yaml.safe_load(text)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", type=Path, help="a simulated log with gt_trajectory.tum beside it")
    parser.add_argument("--until", type=float, default=None, help="only the first N seconds")
    parser.add_argument("--every", type=float, default=2.0, help="window step of the summary, s")
    parser.add_argument("--detail", type=float, nargs=2, default=None, metavar=("T0", "T1"))
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument(
        "--odometry", action="store_true", help="use the log's wheel odometry as the prior"
    )
    args = parser.parse_args()

    from lasermap_cli.config.slam2d import Slam2dConfig
    from lasermap_cli.io.logs import detect_topics, open_log
    from lasermap_cli.io.records import LaserScan
    from lasermap_cli.io.sensors import resolve_odometry
    from lasermap_cli.io.trajectories import read_tum
    from lasermap_cli.slam2d import (
        base_trajectory,
        profiler_odometry,
        profiler_start_pose,
        run_slam2d,
    )
    from lasermap_cli.slam2d.slam import Slam2dParams

    overrides = dict(item.split("=", 1) for item in args.set)
    values = {**Slam2dConfig().model_dump(), **{k: _value(v) for k, v in overrides.items()}}
    params = Slam2dParams(
        **{k: v for k, v in values.items() if k in Slam2dParams.__dataclass_fields__}
    )
    with open_log(args.log) as log:
        topic = detect_topics(log, require_scanner=False).profiler
        assert topic is not None
        scans: list[LaserScan] = []
        for scan in log.scans(topic):
            if args.until is not None and scans and scan.stamp - scans[0].stamp > args.until:
                break
            scans.append(scan)
        T = log.extrinsic("base_link", scans[0].frame_id)
        T_base_profiler = np.eye(4) if T is None else T
        odometry = None
        if args.odometry:
            found = resolve_odometry(log, None, "base_link")
            assert found is not None, "the log has no odometry"
            odometry = profiler_odometry(
                (found.times, found.T_odom_body), found.T_body_base @ T_base_profiler
            )
            print(f"odometry prior from {found.source}")
    started = time.perf_counter()
    result = run_slam2d(
        scans, params, initial_pose=profiler_start_pose(T_base_profiler), odometry=odometry
    )
    wall = time.perf_counter() - started
    estimate = base_trajectory(result.times, result.poses, T_base_profiler)
    odometry = base_trajectory(result.times, result.poses_odometry, T_base_profiler)
    truth = read_tum(args.log.parent / "gt_trajectory.tum").interpolate_matrices(result.times)
    error = estimate.translations[:, :2] - truth[:, :2, 3]
    norm = np.hypot(error[:, 0], error[:, 1])
    odo = np.hypot(*(odometry.translations[:, :2] - truth[:, :2, 3]).T)
    t = result.times - result.times[0]
    print(
        f"{len(scans)} scans, {len(scans) / wall:.0f} scans/s, error RMS "
        f"{np.sqrt(np.mean(norm**2)) * 100:.1f} cm, max {norm.max() * 100:.1f} cm at "
        f"{t[norm.argmax()]:.2f} s, {len(result.loops)} loop closures "
        f"({result.loop_candidates} candidates), {result.stationary_scans} stationary, "
        f"{sum(not s.matched for s in result.status)} scans not matched"
    )
    for start in np.arange(0.0, t[-1], args.every):
        window = (t >= start) & (t < start + 0.5)
        if window.any():
            print(
                f"  t={start:6.1f} s  error {norm[window].mean() * 100:6.1f} cm "
                f"(before loop closure {odo[window].mean() * 100:6.1f}), "
                f"x {error[window, 0].mean() * 100:6.1f}, y {error[window, 1].mean() * 100:6.1f}"
            )
    if args.detail is not None:
        lo, hi = args.detail
        step = np.gradient(truth[:, :2, 3], result.times, axis=0)
        moved = np.gradient(estimate.translations[:, :2], result.times, axis=0)
        for i in np.flatnonzero((t >= lo) & (t <= hi))[::2]:
            s = result.status[i]
            print(
                f"  {t[i]:6.2f} s  error x {error[i, 0] * 100:6.1f} y {error[i, 1] * 100:5.1f} cm"
                f"  velocity true {step[i, 0]:5.2f},{step[i, 1]:5.2f} estimated "
                f"{moved[i, 0]:5.2f},{moved[i, 1]:5.2f} m/s  inliers {s.inlier_ratio:.2f} "
                f"rms {s.rms * 1000:4.1f} mm  degenerate {s.degenerate}"
            )


if __name__ == "__main__":
    main()
