"""slam2d benchmark: the paper-sized survey's profiler (185 s, 25 scans/s, 541 beams).

Simulates the survey (the 3D scanner reduced to a token, slam2d does not read it), then runs
`run_slam2d` in this process ``--repeat`` times (the fastest run counts: this machine's speed
drifts; every run must give the same poses) and measures wall and CPU time, scans/s, the peak
RSS growth of the SLAM (VmHWM before/after) and the accuracy against ground truth
(translational ATE and yaw RMSE of the profiler, aligned by the first pose, before and after
loop closure). Also times the occupancy map. Writes tests/benchmarks/results/slam2d.json (slam2d_seedN.json for another
seed; with ``--odometry-rate`` the log also has drifting wheel odometry, used as the prior:
slam2d_odometry*.json).

    .venv/bin/python tests/benchmarks/bench_slam2d.py [--preset paper] [--seed 0] \
        [--odometry-rate 50] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results" / "slam2d.json"


def _vm_hwm_mb() -> float:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    from lasermap_cli.report import peak_rss_mb

    return peak_rss_mb()


def _errors(est: np.ndarray, gt: np.ndarray) -> dict[str, float]:
    d = est[:, :2] - gt[:, :2]
    dyaw = np.mod(est[:, 2] - gt[:, 2] + math.pi, 2 * math.pi) - math.pi
    return {
        "ate_rmse_m": round(float(np.sqrt(np.mean(np.sum(d**2, axis=1)))), 4),
        "ate_max_m": round(float(np.hypot(d[:, 0], d[:, 1]).max()), 4),
        "yaw_rmse_deg": round(math.degrees(float(np.sqrt(np.mean(dyaw**2)))), 3),
        "end_error_m": round(float(np.hypot(*d[-1])), 4),
    }


def simulate_profiler(
    preset: str, seed: int, odometry_rate: float = 0.0
) -> tuple[Any, np.ndarray, np.ndarray]:
    """The survey (3D scanner reduced to a token: slam2d does not read it), T_base_profiler and
    the true profiler (x, y, yaw) at each scan's mid time."""
    from lasermap_cli.simulate import preset_config, simulate_survey

    survey = simulate_survey(
        preset_config(
            preset,
            seed=seed,
            scanner_slice_rate=1.0,
            scanner_beams=2,
            occupancy_scan_step=1000,
            odometry_rate=odometry_rate,
        )
    )
    scans = survey.profiler_scans
    T_bp = survey.gt_rig.sensor("profiler").T_base_sensor
    tm = np.array([s.stamp + s.time_increment * (len(s.ranges) - 1) / 2 for s in scans])
    T = survey.gt_trajectory.interpolate_matrices(tm, extrapolate=True) @ T_bp
    gt = np.column_stack([T[:, 0, 3], T[:, 1, 3], np.arctan2(T[:, 1, 0], T[:, 0, 0])])
    return survey, T_bp, gt


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--odometry-rate", type=float, default=0.0)
    parser.add_argument(
        "--repeat", type=int, default=3, help="runs of the SLAM; the fastest is reported"
    )
    args = parser.parse_args()
    name = "slam2d" + ("_odometry" if args.odometry_rate > 0 else "")
    name += f"_seed{args.seed}" if args.seed else ""
    results = RESULTS.with_name(f"{name}.json")

    from lasermap_cli.maps.occupancy import profiler_occupancy
    from lasermap_cli.slam2d import (
        base_trajectory,
        profiler_odometry,
        profiler_start_pose,
        run_slam2d,
    )

    t0 = time.perf_counter()
    survey, T_bp, gt = simulate_profiler(args.preset, args.seed, args.odometry_rate)
    sim_s = time.perf_counter() - t0
    scans = survey.profiler_scans

    rss0 = _vm_hwm_mb()
    walls: list[float] = []
    cpus: list[float] = []
    poses: list[np.ndarray] = []
    for _ in range(max(1, args.repeat)):
        t0, c0 = time.perf_counter(), time.process_time()
        odometry = profiler_odometry(survey.odometry, T_bp) if survey.odometry else None
        res = run_slam2d(scans, initial_pose=profiler_start_pose(T_bp), odometry=odometry)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        poses.append(res.poses)
    rss1 = _vm_hwm_mb()
    wall, cpu = min(walls), min(cpus)
    deterministic = all(np.array_equal(poses[0], p) for p in poses[1:])
    t0 = time.perf_counter()
    states, _ = profiler_occupancy(
        scans[::2], base_trajectory(res.times, res.poses, T_bp), T_bp, resolution=0.05
    )
    map_s = time.perf_counter() - t0

    result: dict[str, Any] = {
        "stage": "slam2d",
        "preset": args.preset,
        "seed": args.seed,
        "odometry_rate_hz": args.odometry_rate,
        "odometry_scans": res.odometry_scans,
        "scans": len(scans),
        "beams": len(scans[0].ranges),
        "points": int(sum(int(s.valid.sum()) for s in scans)),
        "wall_s": round(wall, 2),
        "wall_s_runs": [round(w, 2) for w in walls],
        "deterministic": deterministic,
        "cpu_s": round(cpu, 2),
        "scans_per_s": round(len(scans) / wall, 1),
        "scans_per_cpu_s": round(len(scans) / cpu, 1),
        "map_wall_s": round(map_s, 2),
        "map_cells": int(states.size),
        "peak_rss_mb": round(rss1, 1),
        "slam_rss_growth_mb": round(rss1 - rss0, 1),
        "simulate_s": round(sim_s, 1),
        "matched": int(sum(s.matched for s in res.status)),
        "loop_closures": len(res.loops),
        "submaps": len(res.submap_poses),
        "accuracy_odometry": _errors(res.poses_odometry, gt),
        "accuracy": _errors(res.poses, gt),
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
        },
    }
    results.parent.mkdir(parents=True, exist_ok=True)
    results.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
