"""depth2scan benchmark: conversion rate of virtual scans, and maps from them against the laser's.

1. Conversion (one core): the depth frames of a simulated Kinect v2 (512 × 424, 70.6°) turned
   into virtual scans by `VirtualScanner.ranges`, repeated for at least ``--min-seconds``;
   also decoding ``sensor_msgs/Image`` 16UC1 / 32FC1 messages and both together, and the
   whole ``lasermap depth2scan`` command (reading and writing the log included).
2. Mapping, per seed: a walk along a corridor (route ``east``, ``--duration`` s, wheel
   odometry at 50 Hz); ``lasermap depth2scan --virtual-frame profiler`` (footprint 1, the paper's
   rule, and 0.25); ``lasermap slam2d`` with the odometry on the virtual scans and on the
   profiler; ``lasermap compare-maps`` virtual vs laser map (paper 003's Δ) and
   ``lasermap evaluate`` against the ground truth (ATE of trajectory_2d, Umeyama SE(2)).

Writes tests/benchmarks/results/depth2scan.json.

    .venv/bin/python tests/benchmarks/bench_depth2scan.py [--seeds 0,1,2] [--no-mapping]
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

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core, as the target says
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results" / "depth2scan.json"
DEPTH = "/camera/depth/image_raw"


def _survey(seed: int, duration: float, rate: float) -> Any:
    from lasermap_cli.simulate import preset_config, simulate_survey

    camera = {"width": 512, "height": 424, "rate": rate}
    config = preset_config(
        "tiny",
        seed=seed,
        people=0,
        route="east",
        duration=duration,
        scanner_beams=8,
        scanner_slice_rate=10.0,
        odometry_rate=50.0,
        depth_camera=camera,
    )
    return simulate_survey(config)


def _rate(fn: Any, items: list[Any], min_seconds: float) -> dict[str, float]:
    """Items per second of ``fn`` over ``items``, repeated for at least ``min_seconds``."""
    done, start = 0, time.perf_counter()
    cpu = time.process_time()
    while True:
        for item in items:
            fn(item)
        done += len(items)
        wall = time.perf_counter() - start
        if wall >= min_seconds:
            break
    cpu = time.process_time() - cpu
    return {
        "frames": done,
        "wall_s": round(wall, 3),
        "cpu_s": round(cpu, 3),
        "frames_per_s": round(done / wall, 1),  # wall clock: on a shared machine, a floor
        "frames_per_cpu_s": round(done / cpu, 1),  # this process's CPU time
    }


def _conversion(survey: Any, min_seconds: float) -> dict[str, Any]:
    from rosbags.typesys import Stores, get_typestore

    from lasermap_cli.depth2scan import VirtualScanner, VirtualScanParams
    from lasermap_cli.geometry.se3 import invert
    from lasermap_cli.io.images import decode_depth_image
    from lasermap_cli.simulate.camera import T_LINK_OPTICAL, T_base_link, camera_info

    camera = survey.config.depth_camera
    info = camera_info(camera)
    T_base_optical = T_base_link(camera) @ T_LINK_OPTICAL
    T_base_virtual = survey.gt_rig.sensor("profiler").T_base_sensor
    frames = [f.depth for f in survey.depth_frames]
    out: dict[str, Any] = {"image": f"{info.width}x{info.height}", "frames_distinct": len(frames)}
    for footprint in (1.0, 0.25):
        t0 = time.perf_counter()
        scanner = VirtualScanner(
            info, invert(T_base_virtual) @ T_base_optical, VirtualScanParams(footprint=footprint)
        )
        setup = time.perf_counter() - t0
        figures = _rate(scanner.ranges, frames, min_seconds)
        figures["setup_s"] = round(setup, 3)
        figures["pixels_considered"] = round(len(scanner.pixels) / (info.width * info.height), 3)
        out[f"scan_footprint_{footprint:g}"] = figures
    store = get_typestore(Stores.ROS2_HUMBLE)
    Image = store.types["sensor_msgs/msg/Image"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    scanner = VirtualScanner(info, invert(T_base_virtual) @ T_base_optical, VirtualScanParams())
    for encoding in ("16UC1", "32FC1"):
        msgs = []
        for depth in frames:
            raw = (
                np.nan_to_num(np.round(depth * 1000), nan=0).astype("<u2")
                if encoding == "16UC1"
                else depth.astype("<f4")
            )
            msg = Image(
                header=Header(stamp=Time(sec=0, nanosec=0), frame_id="optical"),
                height=info.height,
                width=info.width,
                encoding=encoding,
                is_bigendian=0,
                step=info.width * raw.itemsize,
                data=np.frombuffer(raw.tobytes(), np.uint8),
            )
            msgs.append(
                store.deserialize_cdr(
                    store.serialize_cdr(msg, Image.__msgtype__), Image.__msgtype__
                )
            )
        out[f"decode_{encoding}"] = _rate(decode_depth_image, msgs, min_seconds)
        out[f"decode_and_scan_{encoding}"] = _rate(
            lambda m: scanner.ranges(decode_depth_image(m).depth), msgs, min_seconds
        )
    return out


def _cli(*args: str) -> tuple[float, str]:
    t0 = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "lasermap_cli", *args], capture_output=True, text=True, check=False
    )
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"lasermap {' '.join(args)} failed: {done.stderr.strip()}")
    return wall, done.stdout


def _ate(out: Path, gt: Path) -> dict[str, float]:
    _, text = _cli("evaluate", str(out), "-g", str(gt), "--json")
    t = json.loads(text)["trajectories"]["trajectory_2d.tum"]
    return {
        "ate_rmse_m": round(t["umeyama"]["ape"]["translation_m"]["rmse"], 4),
        "ate_rmse_first_pose_m": round(t["first_pose"]["ape"]["translation_m"]["rmse"], 4),
        "end_error_m": round(t["first_pose"]["end_error_m"], 4),
    }


def _mapping(seed: int, survey: Any, folder: Path) -> dict[str, Any]:
    from lasermap_cli.simulate import write_survey

    log = write_survey(survey, folder, "bag")
    out: dict[str, Any] = {"seed": seed, "depth_frames": len(survey.depth_frames)}
    wall, _ = _cli("-q", "slam2d", str(log), "--profiler-topic", "/profiler/scan",
                   "--odometry-topic", "/odom", "-o", str(folder / "laser"))  # fmt: skip
    out["laser"] = {"slam2d_s": round(wall, 2), **_ate(folder / "laser", folder)}
    for footprint in ("1", "0.25"):
        virtual = folder / f"virtual_{footprint}.bag"
        wall_d, text = _cli("-q", "depth2scan", str(log), "--depth-topic", DEPTH,
                            "--virtual-frame", "profiler", "--footprint", footprint,
                            "-o", str(virtual))  # fmt: skip
        slam = folder / f"slam_{footprint}"
        entry: dict[str, Any] = {"depth2scan_s": round(wall_d, 2), "depth2scan": text.strip()}
        try:
            wall_s, _ = _cli("-q", "slam2d", str(virtual), "--profiler-topic",
                             "/profiler/depth_scan", "--odometry-topic", "/odom",
                             "-o", str(slam))  # fmt: skip
        except RuntimeError as err:
            entry["slam2d_error"] = str(err)
            out[f"virtual_footprint_{footprint}"] = entry
            continue
        entry["slam2d_s"] = round(wall_s, 2)
        entry.update(_ate(slam, folder))
        _, text = _cli("compare-maps", str(slam / "map_2d.yaml"),
                       str(folder / "laser" / "map_2d.yaml"), "--json")  # fmt: skip
        c = json.loads(text)
        entry["vs_laser_map"] = {
            k: c[k]
            for k in (
                "delta_percent",
                "delta_known_percent",
                "occupied_precision",
                "occupied_recall",
                "iou_occupied_tolerant",
                "cells_compared",
                "cells_known_both",
            )
        }
        out[f"virtual_footprint_{footprint}"] = entry
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--duration", type=float, default=9.0)
    parser.add_argument("--rate", type=float, default=5.0, help="camera frames per second")
    parser.add_argument("--min-seconds", type=float, default=2.0)
    parser.add_argument("--no-mapping", action="store_true")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    t0 = time.perf_counter()
    first = _survey(seeds[0], args.duration, args.rate)
    result: dict[str, Any] = {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "machine": {"python": platform.python_version(), "cpu": platform.processor()},
        "simulate_s": round(time.perf_counter() - t0, 2),
        "conversion": _conversion(first, args.min_seconds),
        "mapping": [],
    }
    if not args.no_mapping:
        with tempfile.TemporaryDirectory(prefix="bench_depth2scan.") as tmp:
            for seed in seeds:
                survey = first if seed == seeds[0] else _survey(seed, args.duration, args.rate)
                folder = Path(tmp) / f"seed{seed}"
                result["mapping"].append(_mapping(seed, survey, folder))
                if seed == seeds[0]:
                    wall, text = _cli("-q", "depth2scan", str(folder / "survey.bag"),
                                      "--depth-topic", DEPTH, "-o", str(folder / "e2e.bag"))  # fmt: skip
                    result["command_depth2scan"] = {
                        "wall_s": round(wall, 2),
                        "images": len(survey.depth_frames),
                        "images_per_s_with_io": round(len(survey.depth_frames) / wall, 1),
                        "output": text.strip(),
                    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
