"""Unwind + calibrate benchmark on the paper-sized survey (185 s, ≈19,350 slices, ≈14.5 M points).

Figures: (a) decode + unwind without writing (points/s, peak RSS), (b) ``lasermap unwind`` to
LAZ end to end, (c) ``lasermap calibrate`` from the log's /tf_static guess with the ground-truth
trajectory: wall time, entropy evaluations, rotation/translation error against gt_rig.yaml, and
optionally (d) the same with the slam2d trajectory (``--slam2d``, runs ``lasermap slam2d``
first). Each measurement runs in a fresh subprocess so its peak RSS is its own. Writes
tests/benchmarks/results/unwind_calibrate.json.

    .venv/bin/python tests/benchmarks/bench_unwind_calibrate.py [--preset paper] [--log DIR]
        [--slam2d] [--skip-calibrate]

``--log DIR`` reuses a survey folder written by ``lasermap simulate`` (survey.bag + gt_*).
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

RESULTS = Path(__file__).resolve().parent / "results" / "unwind_calibrate.json"


def _vm_hwm_mb() -> float:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    from lasermap_cli.report import peak_rss_mb

    return peak_rss_mb()


def _unwind_only(log: str, trajectory: str) -> dict[str, Any]:
    """Decode + gate + unwind every batch, writing nothing."""
    from lasermap_cli.config.base import load_config
    from lasermap_cli.config.gating import GatingConfig
    from lasermap_cli.config.unwind import UnwindConfig
    from lasermap_cli.io.logs import open_log
    from lasermap_cli.io.scanner_stream import scanner_batches
    from lasermap_cli.io.sensors import SensorOptions, resolve_sensors
    from lasermap_cli.io.trajectories import read_tum
    from lasermap_cli.unwind import PoseGrid, UnwindStats, to_mount_frame, unwind_points

    cfg = load_config(UnwindConfig)
    gating = load_config(GatingConfig).gating()
    traj = read_tum(trajectory)
    stats = UnwindStats()
    t0, c0 = time.perf_counter(), time.process_time()
    decode_s = 0.0
    with open_log(log) as opened:
        scanner = resolve_sensors(opened, SensorOptions(), profiler=False).require_scanner()
        grid = PoseGrid.from_trajectory(traj, T_right=scanner.T_base_mount, dt=cfg.pose_grid_dt)
        batches = scanner_batches(opened, scanner, gating, cfg.batch_points)
        while True:
            td = time.perf_counter()
            try:
                batch = next(batches)
            except StopIteration:
                break
            decode_s += time.perf_counter() - td
            stats.points_in += batch.points_in
            xyz, _ = to_mount_frame(scanner, batch.xyz, batch.time)
            cloud = unwind_points(
                xyz,
                batch.time,
                batch.slice_index,
                grid,
                None,
                intensity=batch.intensity,
                beam_index=batch.beam,
            )
            stats.points_out += len(cloud)
    wall = time.perf_counter() - t0
    return {
        "mode": "decode+unwind (no write)",
        "wall_s": round(wall, 3),
        "cpu_s": round(time.process_time() - c0, 3),
        "decode_and_gate_s": round(decode_s, 3),
        "unwind_s": round(wall - decode_s, 3),
        "points_in": stats.points_in,
        "points_out": stats.points_out,
        "points_per_s": round(stats.points_in / wall, 1),
        "unwind_points_per_s": round(stats.points_in / max(wall - decode_s, 1e-9), 1),
        "peak_rss_mb": round(_vm_hwm_mb(), 1),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }


def _unwind_command(log: str, trajectory: str, out: str) -> dict[str, Any]:
    from lasermap_cli.config.base import load_config
    from lasermap_cli.config.unwind import UnwindConfig
    from lasermap_cli.pipeline import execute
    from lasermap_cli.stages.unwind import unwind

    config = load_config(UnwindConfig)
    figures = execute(
        "unwind",
        Path(out).parent,
        lambda: unwind(Path(log), Path(trajectory), Path(out), config),
    )
    return {
        "mode": "lasermap unwind → LAZ",
        "wall_s": figures["wall_s"],
        "cpu_s": figures["cpu_s"],
        "points_in": figures["points_in"],
        "points_out": figures["points_out"],
        "points_per_s": figures["points_per_s"],
        "laz_mb": round(Path(out).stat().st_size / 2**20, 1),
        "peak_rss_mb": round(_vm_hwm_mb(), 1),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }


def _calibrate(log: str, trajectory: str, out: str, gt_rig: str) -> dict[str, Any]:
    import numpy as np
    from scipy.spatial.transform import Rotation

    from lasermap_cli.config.base import load_config
    from lasermap_cli.config.calibrate import CalibrateConfig
    from lasermap_cli.io.rig import read_rig
    from lasermap_cli.stages.calibrate import calibrate

    t0 = time.perf_counter()
    figures = calibrate(Path(log), Path(trajectory), Path(out), load_config(CalibrateConfig))
    wall = time.perf_counter() - t0
    truth = read_rig(gt_rig).sensor("scanner").T_base_sensor
    got = read_rig(out).sensor("scanner").T_base_sensor
    guess = figures["initial"]
    from lasermap_cli.geometry.se3 import from_rotation_translation, rpy_deg_to_rotation

    G = from_rotation_translation(
        rpy_deg_to_rotation(guess["rotation_rpy_deg"]), guess["translation"]
    )

    def rot_err(T: Any) -> float:
        return float(np.degrees(Rotation.from_matrix(T[:3, :3] @ truth[:3, :3].T).magnitude()))

    return {
        "mode": "lasermap calibrate",
        "trajectory": trajectory,
        "wall_s": round(wall, 3),
        "calibration_wall_s": figures["calibration_wall_s"],
        "evaluations": figures["evaluations"],
        "pool_points": figures["pool_points"],
        "queries": figures["queries"],
        "held_at_prior": figures["held_at_prior"],
        "stages": [
            {k: s[k] for k in ("sigma", "rounds", "evaluations", "wall_s", "pairs")}
            for s in figures["stages"]
        ],
        "accuracy": {
            "rotation_error_deg_prior": round(rot_err(G), 4),
            "rotation_error_deg": round(rot_err(got), 4),
            "translation_error_mm_prior": [
                round(float(v) * 1000, 2) for v in G[:3, 3] - truth[:3, 3]
            ],
            "translation_error_mm": [round(float(v) * 1000, 2) for v in got[:3, 3] - truth[:3, 3]],
        },
        "peak_rss_mb": round(_vm_hwm_mb(), 1),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }


def _child(kind: str, *args: str) -> dict[str, Any]:
    """Run one measurement in a fresh interpreter; it prints one JSON line."""
    here = str(Path(__file__).parent)
    code = (
        f"import json, sys; sys.path.insert(0, {here!r}); import bench_unwind_calibrate as b; "
        f"print(json.dumps(b.{kind}(*sys.argv[1:])))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, check=False
    )
    if done.returncode != 0:
        raise SystemExit(f"{kind} failed:\n{done.stderr[-3000:]}")
    result: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--log", type=Path, default=None, help="existing survey folder")
    parser.add_argument(
        "--slam2d", action="store_true", help="also calibrate on slam2d's trajectory"
    )
    parser.add_argument("--skip-calibrate", action="store_true")
    args = parser.parse_args()

    work = Path(tempfile.mkdtemp(prefix="bench_unwind_"))
    result: dict[str, Any] = {
        "stage": "unwind+calibrate",
        "preset": args.preset,
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
        },
    }
    if args.log is None:
        from lasermap_cli.simulate import preset_config, simulate_survey, write_survey

        t0 = time.perf_counter()
        survey = simulate_survey(preset_config(args.preset))
        folder = work / "survey"
        write_survey(survey, folder, fmt="bag")
        result["simulate_s"] = round(time.perf_counter() - t0, 1)
        del survey
    else:
        folder = args.log
    log = str(next(p for p in sorted(folder.iterdir()) if p.suffix in (".bag", ".mcap")))
    gt_traj = str(folder / "gt_trajectory.tum")
    gt_rig = str(folder / "gt_rig.yaml")
    result["log"] = log
    result["unwind_no_write"] = _child("_unwind_only", log, gt_traj)
    print(json.dumps(result["unwind_no_write"]), flush=True)
    result["unwind"] = _child(
        "_unwind_command", log, gt_traj, str(work / "out" / "cloud_unwound.laz")
    )
    print(json.dumps(result["unwind"]), flush=True)
    if not args.skip_calibrate:
        result["calibrate"] = _child(
            "_calibrate", log, gt_traj, str(work / "out" / "rig.yaml"), gt_rig
        )
        print(json.dumps(result["calibrate"]), flush=True)
        if args.slam2d:
            slam_out = work / "slam"
            subprocess.run(
                [sys.executable, "-m", "lasermap_cli", "-q", "slam2d", log, "-o", str(slam_out)],
                check=True,
            )
            result["calibrate_slam2d"] = _child(
                "_calibrate",
                log,
                str(slam_out / "trajectory_2d.tum"),
                str(work / "slam_rig.yaml"),
                gt_rig,
            )
            print(json.dumps(result["calibrate_slam2d"]), flush=True)
    result["wall_s"] = result["unwind"]["wall_s"]
    result["peak_rss_mb"] = result["unwind"]["peak_rss_mb"]
    result["points"] = result["unwind"]["points_in"]
    result["workdir"] = str(work)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
