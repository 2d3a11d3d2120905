"""Benchmark: the surfel map (and its navigation map) of a simulated survey.

Simulates the preset (``--preset sample`` for development, ``paper`` for the issue's figures:
185 s, ≈14.5 M points), writes a perfectly unwound survey folder (scanner slices moved into the
world with the true trajectory and rig: cloud.laz, trajectory.tum, rig.yaml), then runs
`make_surfel_map` in a fresh child process twice — surfels only, and surfels + navigation map —
so each peak RSS is the build's own (the child reads the LAZ in 2 M-point chunks). Normal
agreement: for a seeded sample of surfels, the scene's true surface (open3d closest points on
the scene mesh, cylinders with 720 facets) at the surfel mean and at 6 points ±3 cm around it;
a surfel is *planar* when those 7 surface normals agree within 1° and the mean lies within
2 cm of the surface (no corner, edge or person in the voxel); the angle is unsigned (a mesh's
winding does not say which side faces the sensors; the tests check the orientation). The
navigation map is compared with gt_occupancy (a profiler-height map: indicative only).

    nice -n 10 .venv/bin/python tests/benchmarks/bench_surfels.py [--preset sample|paper]

Writes tests/benchmarks/results/surfels_<preset>.json.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
RESULTS = Path(__file__).resolve().parent / "results"
SAMPLE_SURFELS = 200_000


def _peak_mb() -> float:
    with open("/proc/self/status") as handle:
        for line in handle:
            if line.startswith("VmHWM:"):
                return float(line.split()[1]) / 1024.0
    return 0.0


def _case(folder: str, voxel: float, nav: bool, queue: Any) -> None:
    sys.path.insert(0, str(ROOT))
    from lasermap_cli.surfels import SurfelParams
    from lasermap_cli.tools.surfel_map import make_surfel_map, surfel_inputs

    base = _peak_mb()
    out = Path(folder)
    inputs = surfel_inputs(out, output=out / f"surfels_{int(nav)}.ply")
    t0 = time.perf_counter()
    summary = make_surfel_map(
        inputs, SurfelParams(voxel_size=voxel), nav_stem=out / "nav_surfels" if nav else None
    )
    summary["wall_s"] = round(time.perf_counter() - t0, 3)
    summary["peak_rss_mb"] = round(_peak_mb(), 1)
    summary["import_rss_mb"] = round(base, 1)
    queue.put(summary)


def run_case(folder: Path, voxel: float, nav: bool) -> dict[str, Any]:
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_case, args=(str(folder), voxel, nav, queue))
    proc.start()
    result = queue.get()
    proc.join()
    return dict(result)


def write_survey_folder(survey: Any, folder: Path) -> int:
    """cloud.laz (perfectly unwound scanner slices), trajectory.tum, rig.yaml; returns points."""
    from lasermap_cli.cloud import Cloud
    from lasermap_cli.io.clouds import write_cloud
    from lasermap_cli.io.rig import write_rig
    from lasermap_cli.io.trajectories import write_tum

    slices = survey.scanner_slices
    times = np.concatenate([s.time for s in slices])
    xyz = np.concatenate([s.xyz for s in slices])
    world = np.empty_like(xyz)
    T_base_scanner = survey.gt_rig.sensor("scanner").T_base_sensor
    for start in range(0, len(xyz), 1_000_000):  # bounded: (n, 4, 4) matrices are 128 B a point
        part = slice(start, start + 1_000_000)
        T = survey.gt_trajectory.interpolate_matrices(times[part], extrapolate=True)
        T = T @ T_base_scanner
        world[part] = np.einsum("nij,nj->ni", T[:, :3, :3], xyz[part]) + T[:, :3, 3]
    del xyz
    n = len(world)
    write_cloud(
        folder / "cloud.laz",
        Cloud(world, times, np.zeros(n, np.float32), np.zeros(n, np.int64), np.zeros(n, np.int32)),
    )
    write_tum(folder / "trajectory.tum", survey.gt_trajectory)
    write_rig(folder / "rig.yaml", survey.gt_rig)
    return n


def normal_agreement(survey: Any, surfels: Any, seed: int = 0) -> dict[str, Any]:
    """Unsigned angle of the surfel normals to the true surfaces (module docstring)."""
    import open3d as o3d

    o3d_any: Any = o3d
    rng = np.random.default_rng(seed)
    pick = np.sort(rng.choice(len(surfels), min(SAMPLE_SURFELS, len(surfels)), replace=False))
    mean, normal, count = surfels.mean[pick], surfels.normal[pick], surfels.count[pick]
    planarity = surfels.planarity[pick]
    vertices, triangles = survey.scene.mesh(cylinder_segments=720)
    centre = vertices.mean(axis=0)
    scene = o3d_any.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d_any.core.Tensor((vertices - centre).astype(np.float32)),
        o3d_any.core.Tensor(triangles.astype(np.uint32)),
    )
    offsets = np.array(
        [[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
    )
    query = (mean[:, None, :] + 0.03 * offsets[None, :, :] - centre).reshape(-1, 3)
    found = scene.compute_closest_points(o3d_any.core.Tensor(query.astype(np.float32)))
    normals = found["primitive_normals"].numpy().astype(np.float64).reshape(len(mean), 7, 3)
    closest = found["points"].numpy().astype(np.float64).reshape(len(mean), 7, 3)[:, 0] + centre
    normals /= np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-12)
    agree = np.abs(np.einsum("nkj,nj->nk", normals, normals[:, 0])).min(axis=1)
    planar = (agree >= np.cos(np.radians(1.0))) & (np.linalg.norm(mean - closest, axis=1) <= 0.02)
    angle = np.degrees(
        np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", normal, normals[:, 0])), 0, 1))
    )
    out: dict[str, Any] = {
        "sampled_surfels": len(pick),
        "planar_share_of_sample": round(float(planar.mean()), 4),
        "definition": "unsigned angle to the scene surface at the mean; planar: 7 surface "
        "normals (mean, ±3 cm per axis) within 1°, mean within 2 cm of the surface",
    }
    cases = {f"min_points_{k}": planar & (count >= k) for k in (4, 10, 30)}
    # our own planarity figure picks the surfels whose normal is well defined
    for least in (0.3, 0.5, 0.7):
        cases[f"planarity_{least}"] = planar & (planarity >= least)
    for name, sel in cases.items():
        if sel.any():
            out[name] = {
                "planar_surfels": int(sel.sum()),
                "within_2deg": round(float(np.mean(angle[sel] <= 2.0)), 4),
                "within_5deg": round(float(np.mean(angle[sel] <= 5.0)), 4),
                "median_deg": round(float(np.median(angle[sel])), 3),
                "p95_deg": round(float(np.percentile(angle[sel], 95)), 3),
            }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="sample")
    parser.add_argument("--voxel", type=float, default=0.1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a simulation parameter, e.g. --set scanner_beams=760",
    )
    parser.add_argument("--keep", type=Path, help="copy the survey folder's outputs here")
    args = parser.parse_args()
    overrides = {
        k: float(v) if "." in v else int(v) for k, v in (a.split("=", 1) for a in args.set)
    }
    sys.path.insert(0, str(ROOT))
    from lasermap_cli.io.grids import OccupancyGrid, read_map_server
    from lasermap_cli.io.surfels import read_surfels
    from lasermap_cli.maps.compare import compare_grids
    from lasermap_cli.simulate import preset_config, simulate_survey

    t0 = time.perf_counter()
    survey = simulate_survey(preset_config(args.preset, seed=args.seed, **overrides))
    simulate_s = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        points = write_survey_folder(survey, folder)
        print(f"simulated {points:,} points in {simulate_s:.0f} s", flush=True)
        surfels_only = run_case(folder, args.voxel, nav=False)
        print(json.dumps(surfels_only), flush=True)
        with_nav = run_case(folder, args.voxel, nav=True)
        print(json.dumps(with_nav), flush=True)
        surfels = read_surfels(folder / "surfels_0.ply")
        agreement = normal_agreement(survey, surfels, args.seed)
        nav = read_map_server(folder / "nav_surfels.yaml")
        gt: OccupancyGrid = survey.gt_occupancy
        versus = compare_grids(nav, gt, tolerance=0.1).to_dict()
        if args.keep is not None:
            import shutil

            args.keep.mkdir(parents=True, exist_ok=True)
            for name in ("surfels_0.ply", "nav_surfels.yaml", "nav_surfels.pgm", "nav_surfels.png"):
                shutil.copy(folder / name, args.keep / name)
    report = {
        "stage": "surfel-map",
        "preset": args.preset,
        "seed": args.seed,
        "overrides": overrides,
        "voxel": args.voxel,
        "points": points,
        "surfels": surfels_only["surfels"],
        "build_s": surfels_only["build_s"],
        "wall_s": surfels_only["wall_s"],
        "peak_rss_mb": surfels_only["peak_rss_mb"],
        "with_navigation": {
            "wall_s": with_nav["wall_s"],
            "navigation_s": round(with_nav["total_s"] - surfels_only["total_s"], 3),
            "peak_rss_mb": with_nav["peak_rss_mb"],
            "navigation": with_nav["navigation"],
        },
        "normal_agreement": agreement,
        "navigation_vs_gt_occupancy": {
            k: versus[k]
            for k in (
                "occupied_precision",
                "occupied_recall",
                "occupied_recall_seen",
                "free_recall",
                "free_outside",
                "delta_known_percent",
            )
        },
        "runs": {"surfels": surfels_only, "surfels_and_navigation": with_nav},
        "machine": {
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
        },
        "command": "nice -n 10 .venv/bin/python tests/benchmarks/bench_surfels.py "
        + " ".join([f"--preset {args.preset}", *(f"--set {a}" for a in args.set)]),
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    suffix = "".join(f"_{k}{v}" for k, v in overrides.items())
    path = RESULTS / f"surfels_{args.preset}{suffix}.json"
    path.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps({k: report[k] for k in ("points", "surfels", "build_s", "peak_rss_mb")}))
    print(json.dumps(agreement, indent=1))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
