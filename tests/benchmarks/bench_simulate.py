"""Simulator benchmark: generate a preset (default: paper) and write it as a log.

Figures: wall/CPU time and peak RSS of simulation and writing, slice/point/scan counts, log
size, and the accuracy of the scanner points against the scene mesh (median distance with the
true trajectory and extrinsics). Writes tests/benchmarks/results/simulate.json.

    .venv/bin/python tests/benchmarks/bench_simulate.py [--preset paper] [--format bag]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results" / "simulate.json"


def _accuracy(survey: Any, sample: int = 200_000) -> dict[str, float]:
    import open3d as o3d

    T_bs = survey.gt_rig.sensor("scanner").T_base_sensor
    step = max(1, len(survey.scanner_slices) // 2000)
    picked = survey.scanner_slices[::step]
    xyz = np.concatenate([s.xyz for s in picked])[:sample]
    t = np.concatenate([s.time for s in picked])[:sample]
    T = survey.gt_trajectory.interpolate_matrices(t) @ T_bs
    world = np.einsum("nij,nj->ni", T[:, :3, :3], xyz) + T[:, :3, 3]
    v, f = survey.scene.mesh()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
    d = scene.compute_distance(o3d.core.Tensor(world.astype(np.float32))).numpy()
    return {"median_m": float(np.median(d)), "frac_over_5cm": float(np.mean(d > 0.05))}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--format", default="bag")
    parser.add_argument("--out", default=None, help="keep the survey here (default: temporary)")
    args = parser.parse_args()

    from lasermap_cli.report import peak_rss_mb
    from lasermap_cli.simulate import preset_config, simulate_survey, write_survey

    config = preset_config(args.preset)
    t0, c0 = time.perf_counter(), time.process_time()
    survey = simulate_survey(config)
    sim_wall, sim_cpu = time.perf_counter() - t0, time.process_time() - c0
    rss_sim = peak_rss_mb()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out) if args.out else Path(tmp)
        t1, c1 = time.perf_counter(), time.process_time()
        log = write_survey(survey, out, args.format)
        write_wall, write_cpu = time.perf_counter() - t1, time.process_time() - c1
        size = (
            sum(p.stat().st_size for p in log.rglob("*") if p.is_file())
            if log.is_dir()
            else log.stat().st_size
        )
    result = {
        "stage": "simulate",
        "preset": args.preset,
        "format": args.format,
        "wall_s": round(sim_wall + write_wall, 2),
        "simulate_wall_s": round(sim_wall, 2),
        "simulate_cpu_s": round(sim_cpu, 2),
        "write_wall_s": round(write_wall, 2),
        "write_cpu_s": round(write_cpu, 2),
        "peak_rss_mb": round(peak_rss_mb(), 1),
        "peak_rss_after_simulate_mb": round(rss_sim, 1),
        "points": survey.summary["scanner_points"],
        "slices": survey.summary["scanner_slices"],
        "profiler_scans": survey.summary["profiler_scans"],
        "log_bytes": size,
        "walk": survey.summary["walk"],
        "accuracy": _accuracy(survey),
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
