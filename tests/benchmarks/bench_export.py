"""Benchmark: export of a paper-sized cloud (synthetic, 14.5 M points) to LAZ and PLY.

Side by side, in the same run, with the bare library writes of the same arrays (laspy in one
go for LAZ, open3d's tensor writer for PLY), so the ratio shows what lasermap's layer costs;
plus `lasermap export-map` on the written LAZ (read + write PLY). Every case runs in its own
child process, which builds the cloud first and then reports the peak RSS *above* that
baseline (memory used by the export itself, the cloud excluded; for ``export_map_laz_to_ply``
the baseline precedes reading, so its extra peak includes the cloud read from the file:
subtract ``cloud_record_mb``).

    .venv/bin/python tests/benchmarks/bench_export.py [--points 14500000]

Writes tests/benchmarks/results/export.json.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import resource
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results" / "export.json"


def _rss_mb() -> float:
    with open("/proc/self/status") as handle:
        for line in handle:
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) / 1024.0
    return 0.0


def _peak_mb() -> float:
    """Peak RSS since the last `_reset_peak` (VmHWM), else since the start."""
    with open("/proc/self/status") as handle:
        for line in handle:
            if line.startswith("VmHWM:"):
                return float(line.split()[1]) / 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _reset_peak() -> None:
    """Reset the kernel's peak-RSS mark (Linux ≥ 4.0: write 5 to clear_refs)."""
    import gc

    gc.collect()
    try:
        with open("/proc/self/clear_refs", "w") as handle:
            handle.write("5")
    except OSError:
        pass


def make_cloud(n: int):  # type: ignore[no-untyped-def]
    from lasermap_cli.cloud import Cloud

    rng = np.random.default_rng(0)
    slices = 19_350
    per = n // slices + 1
    slice_index = np.minimum(np.arange(n) // per, slices - 1).astype(np.int64)
    t = 1_700_000_000.0 + slice_index * (185.0 / slices) + (np.arange(n) % per) * 1e-5
    xyz = np.empty((n, 3))
    xyz[:, 0] = rng.uniform(-40, 40, n)
    xyz[:, 1] = rng.uniform(-30, 30, n)
    xyz[:, 2] = rng.uniform(-0.1, 3.0, n)
    intensity = rng.uniform(0, 1, n).astype(np.float32)
    beam = (np.arange(n) % per).astype(np.int32)
    return Cloud(xyz, t, intensity, slice_index, beam)


def _case(name: str, n: int, folder: str, queue: Any) -> None:
    import laspy  # imported before the baseline
    import open3d  # noqa: F401

    import lasermap_cli.stages.export  # noqa: F401

    out = Path(folder)
    cloud = make_cloud(n) if name != "export_map_laz_to_ply" else None
    _reset_peak()
    base_rss = _rss_mb()
    t0 = time.perf_counter()
    if name == "lasermap_laz":
        from lasermap_cli.io.clouds import write_cloud

        path = write_cloud(out / "ours.laz", cloud)
    elif name == "laspy_laz":
        import laspy

        header = laspy.LasHeader(point_format=6, version="1.4")
        header.scales = np.full(3, 0.0001)
        header.offsets = np.floor(cloud.xyz.min(axis=0))
        las = laspy.LasData(header)
        las.x, las.y, las.z = cloud.xyz[:, 0], cloud.xyz[:, 1], cloud.xyz[:, 2]
        las.intensity = np.round(cloud.intensity * 65535).astype(np.uint16)
        las.gps_time = cloud.time
        las.point_source_id = (cloud.slice_index % 65536).astype(np.uint16)
        path = out / "bare.laz"
        las.write(path)  # laspy picks its best backend (lazrs parallel), as write_cloud does
    elif name == "lasermap_ply":
        from lasermap_cli.io.clouds import write_cloud

        path = write_cloud(out / "ours.ply", cloud)
    elif name == "open3d_ply":
        import open3d as o3d

        pcd = o3d.t.geometry.PointCloud()
        pcd.point.positions = o3d.core.Tensor(cloud.xyz)
        pcd.point["intensity"] = o3d.core.Tensor(cloud.intensity[:, None])
        pcd.point["time"] = o3d.core.Tensor(cloud.time[:, None])
        pcd.point["slice"] = o3d.core.Tensor(cloud.slice_index.astype(np.int32)[:, None])
        path = out / "bare.ply"
        o3d.t.io.write_point_cloud(str(path), pcd)
    elif name == "export_map_laz_to_ply":  # reads the LAZ the lasermap_laz case wrote
        from lasermap_cli.config.export import ExportConfig
        from lasermap_cli.stages.export import export

        export(out / "ours.laz", ExportConfig(format="ply"), output=out / "exp.ply")
        path = out / "exp.ply"
    else:
        raise ValueError(name)
    wall = time.perf_counter() - t0
    del cloud
    queue.put(
        {
            "case": name,
            "wall_s": round(wall, 3),
            "points_per_s": round(n / wall),
            "peak_rss_mb": round(_peak_mb(), 1),
            "extra_peak_mb": round(_peak_mb() - base_rss, 1),
            "cloud_rss_mb": round(base_rss, 1),
            "file_mb": round(path.stat().st_size / 2**20, 1),
            # xyz f64 ×3 + time f64 + intensity f32 + slice i64 + beam i32 = 48 bytes a point
            "cloud_record_mb": round(n * 48 / 2**20, 1),
        }
    )


def run_case(name: str, n: int, folder: str) -> dict[str, Any]:
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_case, args=(name, n, folder, queue))
    proc.start()
    result = queue.get()
    proc.join()
    return dict(result)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=14_500_000)
    args = parser.parse_args()
    cases = ["lasermap_laz", "laspy_laz", "lasermap_ply", "open3d_ply", "export_map_laz_to_ply"]
    results = {}
    with tempfile.TemporaryDirectory() as folder:
        for name in cases:
            results[name] = run_case(name, args.points, folder)
            print(json.dumps(results[name]))
    ratios = {
        "laz_wall_ratio_lasermap_vs_laspy": round(
            results["lasermap_laz"]["wall_s"] / results["laspy_laz"]["wall_s"], 3
        ),
        "ply_wall_ratio_lasermap_vs_open3d": round(
            results["lasermap_ply"]["wall_s"] / results["open3d_ply"]["wall_s"], 3
        ),
    }
    report = {
        "stage": "export",
        "points": args.points,
        "wall_s": results["export_map_laz_to_ply"]["wall_s"],
        "peak_rss_mb": results["export_map_laz_to_ply"]["peak_rss_mb"],
        "cases": results,
        "ratios": ratios,
        "machine": {
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
        },
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(ratios))


if __name__ == "__main__":
    main()
