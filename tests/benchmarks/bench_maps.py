"""Benchmark: the 2D maps and the 3D occupancy grid of simulated surveys against the scene.

For each scene (the plain building, and the building with the hard cases: partitions below the
ceiling, glass panels that return nothing, a railing of thin bars, open doors) and seed, it
simulates the preset, writes a perfectly unwound survey folder (scanner slices moved into the
world with the true trajectory and rig, as bench_surfels does: the maps are scored, not the
SLAM), runs the export stage (navigation map + 3D occupancy, as `lasermap export-map OUT
--occupancy --occupancy3d` does) and builds the profiler map from the profiler scans on the
true trajectory. Truth comes from the scene itself (`Scene.band_truth`: occupied where a
surface lies in the height band, free where the walked path reaches without crossing one):

- the navigation map and the profiler map against the robot's band (step_height,
  robot_height] above the floor — what a robot must avoid;
- the profiler map also against its own plane (profiler height ± 5 cm) — what it can see;
- the 3D grid against the scene's surfaces sampled every 2 cm (`voxel_agreement`).

Figures per map: occupied precision / recall (and recall of the walls the map saw) within
10 cm, free recall, free_outside (share of free cells farther than 10 cm from the reachable
truth), tolerant IoU (compare.py).

    nice -n 10 .venv/bin/python tests/benchmarks/bench_maps.py [--preset sample] [--seeds 0 1 2]
        [--min-points N] [--dynamic-removal]

Writes tests/benchmarks/results/maps_<preset>[_minN][_dyn][_<scene> when one].json. With ``--only-3d`` (the paper preset's
size check) it builds only the 3D grid, in a fresh child process so that its wall time and peak
RSS are the build's own (the cloud streamed from cloud.laz in 2 M-point chunks), and scores it;
that writes maps3d_<preset>.json.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
RESULTS = Path(__file__).resolve().parent / "results"
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

KEYS = (
    "occupied_precision",
    "occupied_recall",
    "occupied_recall_seen",
    "free_recall",
    "free_outside",
    "iou_occupied_tolerant",
)


def _scores(grid: Any, truth: Any) -> dict[str, float]:
    from lasermap_cli.maps.compare import compare_grids

    result = compare_grids(grid, truth, tolerance=0.1).to_dict()
    return {k: round(float(result[k]), 4) for k in KEYS}


def run_case(
    preset: str, seed: int, hard_cases: bool, folder: Path, nav: dict[str, Any]
) -> dict[str, Any]:
    from bench_surfels import write_survey_folder

    from lasermap_cli.config.export import ExportConfig
    from lasermap_cli.io.grids import OccupancyGrid, read_map_server
    from lasermap_cli.io.voxels import read_voxels_npz
    from lasermap_cli.maps.occupancy import profiler_occupancy
    from lasermap_cli.maps.occupancy3d import voxel_agreement
    from lasermap_cli.simulate import preset_config, simulate_survey
    from lasermap_cli.stages.export import export

    t0 = time.perf_counter()
    survey = simulate_survey(preset_config(preset, seed=seed, hard_cases=hard_cases))
    points = write_survey_folder(survey, folder)
    t_sim = time.perf_counter() - t0
    config = ExportConfig(occupancy=True, occupancy3d=True, **nav)
    t0 = time.perf_counter()
    summary = export(folder, config, write_points=False)
    t_export = time.perf_counter() - t0
    nav = read_map_server(folder / "occupancy.yaml")
    T_profiler = survey.gt_rig.sensor("profiler").T_base_sensor
    states, counts = profiler_occupancy(
        survey.profiler_scans, survey.gt_trajectory, T_profiler, resolution=0.05
    )
    profiler = OccupancyGrid(states, counts.resolution, (*counts.origin, 0.0))

    scene = survey.scene
    vertices, _ = scene.mesh(cylinder_segments=8)
    lo = tuple(vertices[:, :2].min(axis=0) - 1.0)
    hi = tuple(vertices[:, :2].max(axis=0) + 1.0)
    path = survey.gt_trajectory.translations[:, :2]
    floor = float(scene.z_min)
    band = scene.band_truth(
        lo,
        hi,
        0.05,
        floor + config.step_height,
        floor + config.robot_height,
        path,
    )
    profiler_z = float(
        np.median(
            (survey.gt_trajectory.interpolate_matrices(survey.gt_trajectory.times) @ T_profiler)[
                :, 2, 3
            ]
        )
    )
    plane = scene.band_truth(lo, hi, 0.05, profiler_z - 0.05, profiler_z + 0.05, path)
    grid3d = read_voxels_npz(folder / "occupancy3d.npz")
    agreement = voxel_agreement(grid3d, scene.surface_points(0.02))
    o3 = summary["occupancy3d"]
    return {
        "preset": preset,
        "seed": seed,
        "scene": "hard_cases" if hard_cases else "building",
        "points": points,
        "simulate_s": round(t_sim, 2),
        "export_s": round(t_export, 2),
        "navigation_vs_band": _scores(nav, band),
        "profiler_vs_band": _scores(profiler, band),
        "profiler_vs_plane": _scores(profiler, plane),
        "profiler_plane_z": round(profiler_z, 3),
        "occupancy3d": {
            "resolution": o3["resolution"],
            "build_s": o3["seconds"],
            "voxels": o3["voxels"],
            "occupied": o3["occupied"],
            "free": o3["free"],
            **{k: round(float(v), 4) for k, v in agreement.items()},
        },
    }


def _peak_mb() -> float:
    with open("/proc/self/status") as handle:
        for line in handle:
            if line.startswith("VmHWM:"):
                return float(line.split()[1]) / 1024.0
    return 0.0


def _build_3d(folder: str, queue: Any) -> None:
    sys.path.insert(0, str(ROOT))
    from lasermap_cli.config.export import ExportConfig
    from lasermap_cli.progress import progress_bar
    from lasermap_cli.stages.export import _load_poses, _write_occupancy3d

    base = _peak_mb()
    out = Path(folder)
    t0 = time.perf_counter()
    poses = _load_poses(out, None, None, [])
    section = _write_occupancy3d(
        out / "cloud.laz", poses, ExportConfig(occupancy3d=True), out / "occupancy3d", progress_bar
    )
    section["wall_s"] = round(time.perf_counter() - t0, 2)
    section["peak_rss_mb"] = round(_peak_mb(), 1)
    section["import_rss_mb"] = round(base, 1)
    queue.put(section)


def run_3d(preset: str, seed: int, hard_cases: bool, folder: Path) -> dict[str, Any]:
    from bench_surfels import write_survey_folder

    from lasermap_cli.io.voxels import read_voxels_npz
    from lasermap_cli.maps.occupancy3d import voxel_agreement
    from lasermap_cli.simulate import preset_config, simulate_survey

    survey = simulate_survey(preset_config(preset, seed=seed, hard_cases=hard_cases))
    points = write_survey_folder(survey, folder)
    scene = survey.scene
    del survey
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_build_3d, args=(str(folder), queue))
    proc.start()
    section = dict(queue.get())
    proc.join()
    agreement = voxel_agreement(
        read_voxels_npz(folder / "occupancy3d.npz"), scene.surface_points(0.02)
    )
    return {
        "preset": preset,
        "seed": seed,
        "scene": "hard_cases" if hard_cases else "building",
        "points": points,
        **{k: v for k, v in section.items() if k not in ("bt", "npz", "ply")},
        **{k: round(float(v), 4) for k, v in agreement.items()},
    }


def _summary(cases: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean and worst (min for shares that should be high, max for free_outside) per scene."""
    out: dict[str, Any] = {}
    for scene in sorted({c["scene"] for c in cases}):
        mine = [c for c in cases if c["scene"] == scene]
        row: dict[str, Any] = {}
        for group in ("navigation_vs_band", "profiler_vs_band", "profiler_vs_plane"):
            row[group] = {}
            for key in KEYS:
                values = [c[group][key] for c in mine]
                worst = max(values) if key == "free_outside" else min(values)
                row[group][key] = {"mean": round(float(np.mean(values)), 4), "worst": worst}
        row["occupancy3d"] = {
            key: round(float(np.mean([c["occupancy3d"][key] for c in mine])), 4)
            for key in ("occupied_precision", "occupied_recall", "free_precision", "agreement")
        }
        out[scene] = row
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="sample")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--scenes", nargs="+", default=["building", "hard_cases"])
    parser.add_argument("--only-3d", action="store_true", help="the 3D grid's size check")
    parser.add_argument("--min-points", type=int, help="occupancy_min_points (default: config)")
    parser.add_argument(
        "--dynamic-removal", action="store_true", help="export's dynamic removal before the map"
    )
    args = parser.parse_args()
    if args.only_3d:
        cases3d = []
        for scene in args.scenes:
            for seed in args.seeds:
                with tempfile.TemporaryDirectory(prefix="bench_maps3d_") as tmp:
                    cases3d.append(run_3d(args.preset, seed, scene == "hard_cases", Path(tmp)))
                print(json.dumps(cases3d[-1]), flush=True)
        path = RESULTS / f"maps3d_{args.preset}.json"
        command = (
            f"nice -n 10 .venv/bin/python tests/benchmarks/bench_maps.py --only-3d --preset "
            f"{args.preset} --seeds {' '.join(map(str, args.seeds))} --scenes "
            f"{' '.join(args.scenes)}"
        )
        text = {"command": command, "machine": platform.platform(), "cases": cases3d}
        path.write_text(json.dumps(text, indent=2) + "\n")
        print(f"wrote {path}")
        return
    nav: dict[str, Any] = {"dynamic_removal": bool(args.dynamic_removal)}
    if args.min_points is not None:
        nav["occupancy_min_points"] = args.min_points
    tag = "".join(
        [
            f"_min{args.min_points}" if args.min_points else "",
            "_dyn" if args.dynamic_removal else "",
            f"_{args.scenes[0]}" if len(args.scenes) == 1 else "",
        ]
    )
    cases = []
    for scene in args.scenes:
        for seed in args.seeds:
            with tempfile.TemporaryDirectory(prefix="bench_maps_") as tmp:
                case = run_case(args.preset, seed, scene == "hard_cases", Path(tmp), nav)
            cases.append(case)
            print(json.dumps(case), flush=True)
    flags = (f" --min-points {args.min_points}" if args.min_points else "") + (
        " --dynamic-removal" if args.dynamic_removal else ""
    )
    result = {
        "command": f"nice -n 10 .venv/bin/python tests/benchmarks/bench_maps.py --preset "
        f"{args.preset} --seeds {' '.join(map(str, args.seeds))} --scenes "
        f"{' '.join(args.scenes)}{flags}",
        "navigation_config": nav,
        "machine": platform.platform(),
        "definition": "2D: compare.py against Scene.band_truth at 5 cm, tolerance 10 cm "
        "(band: step_height..robot_height over the floor; plane: profiler height ± 5 cm); "
        "3D: voxel_agreement against the scene surfaces sampled every 2 cm, 1 voxel tolerance "
        "for occupied, free wrong when a surface lies > 2 cm inside the voxel",
        "summary": _summary(cases),
        "cases": cases,
    }
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / f"maps_{args.preset}{tag}.json"
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
