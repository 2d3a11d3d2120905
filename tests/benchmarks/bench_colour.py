"""Colour benchmark: `Colourizer` at the paper survey's scanner density on a short walk.

Simulates the tiny walk with the paper's scanner (104.6 lines/s × 760 beams) and a colour
camera (192×108, ``--rate`` Hz), builds the cloud from the true poses, and times
`Colourizer` setup and `Colourizer.add` per image (wall and CPU; the first image, which
loads the compiled kernels, is left out). The paper survey (185 s at
30 Hz: 5550 images) is extrapolated from the per-image figure. Writes
tests/benchmarks/results/colour.json.

    .venv/bin/python tests/benchmarks/bench_colour.py [--rate 30] [--duration 14]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from lasermap_cli.colour import Colourizer, ColourParams
from lasermap_cli.io.images import ColourImage
from lasermap_cli.simulate import preset_config, simulate_survey
from lasermap_cli.simulate.camera import T_LINK_OPTICAL, T_base_rgb_link, rgb_camera_info

RESULTS = Path(__file__).resolve().parent / "results" / "colour.json"
PAPER_IMAGES = 185 * 30


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=30.0, help="camera frames per second")
    parser.add_argument("--duration", type=float, default=14.0, help="walk length, s")
    args = parser.parse_args()
    survey = simulate_survey(
        preset_config(
            "tiny",
            duration=args.duration,
            scanner_slice_rate=104.6,
            scanner_beams=760,
            rgb_camera={"rate": args.rate},
        )
    )
    T_base_scanner = survey.gt_rig.sensor("scanner").T_base_sensor
    parts, times = [], []
    for s in survey.scanner_slices:
        T = survey.gt_trajectory.interpolate_matrices(s.time) @ T_base_scanner
        parts.append(np.einsum("nij,nj->ni", T[:, :3, :3], s.xyz) + T[:, :3, 3])
        times.append(s.time)
    xyz, t = np.concatenate(parts), np.concatenate(times)
    config = survey.config.rgb_camera
    assert config is not None
    info = rgb_camera_info(config)
    T_base_optical = T_base_rgb_link(config) @ T_LINK_OPTICAL
    images = [ColourImage(f.stamp, info.frame_id, f.rgb) for f in survey.rgb_frames]
    wall0, cpu0 = time.perf_counter(), time.process_time()
    colourizer = Colourizer(xyz, t, info, T_base_optical, survey.gt_trajectory, ColourParams())
    setup_s, setup_cpu_s = time.perf_counter() - wall0, time.process_time() - cpu0
    colourizer.add(images[0])  # the first call loads (or compiles) the numba kernels
    wall1, cpu1 = time.perf_counter(), time.process_time()
    for image in images[1:]:
        colourizer.add(image)
    wall2, cpu2 = time.perf_counter(), time.process_time()
    result = colourizer.result()
    per_image = (wall2 - wall1) / (len(images) - 1)
    figures = {
        "points": len(xyz),
        "points_per_s": len(xyz) / args.duration,
        "images": len(images),
        "coloured_share": float(result.coloured.mean()),
        "setup_s": setup_s,
        "setup_cpu_s": setup_cpu_s,
        "per_image_ms": per_image * 1e3,
        "per_image_cpu_ms": (cpu2 - cpu1) / (len(images) - 1) * 1e3,
        "paper_estimate_s": per_image * PAPER_IMAGES,
        "machine": platform.processor() or platform.machine(),
        "command": f"bench_colour.py --rate {args.rate:g} --duration {args.duration:g}",
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(figures, indent=2) + "\n")
    print(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()
