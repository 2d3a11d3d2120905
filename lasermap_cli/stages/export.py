"""Stage export: a survey's cloud (or any cloud file) to LAS/LAZ, PLY, PCD or E57, with
optional filters, dynamic-point removal, the navigation map, the floor and ceiling grids, the
3D occupancy grid and a KITTI/TUM trajectory; the pipeline's export stage writes the
navigation map (``occupancy.pgm/.yaml/.png``). Dynamic removal drops the points other passes saw
through, or (``dynamic_action: classify``) keeps them in the written cloud with classification
`DYNAMIC_CLASS`; the maps never see them.

The 3D occupancy grid is built first, in its own pass over the cloud file chunk by chunk
(memory: the chunk and the voxel grid, not the cloud); it does not see the export's filters.
"""

from __future__ import annotations

import os
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.cloud import Cloud
from lasermap_cli.config.base import params_from
from lasermap_cli.config.export import DYNAMIC_CLASS, ExportConfig
from lasermap_cli.errors import ExportError, InputError
from lasermap_cli.geometry.bounds import column_max, column_min
from lasermap_cli.geometry.origins import sensor_origins
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.atomic import atomic_path, staged_outputs
from lasermap_cli.io.clouds import (
    check_cloud,
    cloud_format,
    read_cloud_fields,
    read_point_chunks,
    write_cloud,
)
from lasermap_cli.io.grids import OccupancyGrid, write_map_server, write_png_preview
from lasermap_cli.io.height_grids import write_height_grid
from lasermap_cli.io.rig import read_rig
from lasermap_cli.io.trajectories import read_tum, write_kitti, write_tum
from lasermap_cli.io.voxels import write_octomap, write_voxel_centres, write_voxels_npz
from lasermap_cli.maps import filters
from lasermap_cli.maps.floor_ceiling import FloorCeilingParams, floor_ceiling
from lasermap_cli.maps.navigation import NavigationParams, navigation_map
from lasermap_cli.maps.occupancy3d import Occupancy3dParams, VoxelAccumulator
from lasermap_cli.pipeline import ProgressFactory, Section, StageContext
from lasermap_cli.progress import progress_bar

__all__ = ["SURVEY_CLOUDS", "export", "find_survey_cloud", "run"]

SURVEY_CLOUDS = ("cloud.laz", "cloud_unwound.laz")
SURVEY_TRAJECTORIES = ("trajectory.tum", "trajectory_2d.tum")
SCANNER_ROLES = ("scanner", "actuated")
#: rays cast for the navigation map's free space, at most
MAX_FREE_SPACE_RAYS = 2_000_000

F64 = NDArray[np.float64]
Poses = tuple[Trajectory, F64, str]  # trajectory, T_base_scanner, the trajectory's path


def run(ctx: StageContext) -> Section:
    """The pipeline's export stage: the navigation map of OUT's final cloud."""
    assert isinstance(ctx.config, ExportConfig)
    config = ctx.config.model_copy(update={"occupancy": True})
    return export(ctx.out_dir, config, progress=ctx.progress, write_points=False)


def find_survey_cloud(folder: Path) -> Path:
    """OUT/cloud.laz, else OUT/cloud_unwound.laz; `InputError` when neither exists."""
    for name in SURVEY_CLOUDS:
        if (folder / name).is_file():
            return folder / name
    raise InputError(
        f"{folder} holds no cloud ({' or '.join(SURVEY_CLOUDS)}); run unwind/refine first"
    )


def export(
    source: Path,
    config: ExportConfig,
    *,
    output: Path | None = None,
    trajectory: Path | None = None,
    rig: Path | None = None,
    occupancy_stem: Path | None = None,
    progress: ProgressFactory | None = None,
    write_points: bool = True,
) -> Section:
    """Export ``source`` (a survey folder or a cloud file) as ``config`` says; returns a summary.

    With ``write_points`` off only the maps and trajectory are written (the pipeline's export
    stage, whose cloud is already OUT/cloud.laz). Writes the cloud to ``output`` (default:
    OUT/map.<format> for a folder, the input's stem with the new extension for a file), and
    when asked the navigation map (``occupancy_stem``.pgm/.yaml/.png, default OUT/occupancy)
    and the trajectory (OUT/trajectory_kitti.txt + times, or OUT/trajectory_export.tum), the
    floor and ceiling grids (OUT/floor.pgm/.yaml, OUT/ceiling.pgm/.yaml) and the 3D occupancy
    (OUT/occupancy3d.bt/.npz, OUT/occupancy3d_occupied.ply). Every file is written atomically.
    """
    make_bar = progress or progress_bar
    if source.is_dir():
        cloud_path = find_survey_cloud(source)
    elif source.is_file():
        cloud_path = source
    else:
        raise InputError(f"no such survey folder or cloud file: {source}")
    fmt = config.format
    if output is None:
        output = _default_output(source, cloud_path, fmt)
    elif cloud_format(output) != fmt:
        raise ExportError(
            f"output {output.name} does not match the format '{fmt}' (use a .{fmt} name)"
        )
    _check_writable(output)
    out_dir = source if source.is_dir() else output.parent
    warnings: list[str] = []
    summary: Section = {"input": str(cloud_path), "output": str(output), "format": fmt}
    started = time.perf_counter()
    poses = None
    if config.occupancy3d:  # before the whole cloud is read: this pass streams it
        poses = _load_poses(source, trajectory, rig, warnings)
        summary["occupancy3d"] = _write_occupancy3d(
            cloud_path, poses, config, out_dir / "occupancy3d", make_bar
        )
        needs_cloud = config.occupancy or config.floor_ceiling or config.trajectory_format != "none"
        if not (write_points or needs_cloud):  # the 3D grid alone: never hold the whole cloud
            rays = summary["occupancy3d"]["rays"]
            summary.update(output=None, counts={"input_points": rays}, warnings=warnings)
            return summary

    cloud, extras = read_cloud_fields(cloud_path)
    if len(cloud) == 0:
        raise ExportError(f"{cloud_path} holds no points: nothing to export")
    check_cloud(cloud)
    counts: dict[str, int] = {"input_points": len(cloud)}

    def select(keep: NDArray[Any]) -> None:
        nonlocal cloud, extras
        cloud = cloud.select(keep)
        extras = {k: v[keep] for k, v in extras.items()}

    if config.crop is not None:
        select(filters.crop_mask(cloud.xyz, config.crop))
        counts["after_crop"] = len(cloud)
    need_poses = (
        config.dynamic_removal
        or (config.occupancy and config.occupancy_rays)
        or config.trajectory_format != "none"
    )
    if need_poses and poses is None:
        try:
            poses = _load_poses(source, trajectory, rig, warnings)
        except InputError:
            if config.dynamic_removal or config.trajectory_format != "none":
                raise
            warnings.append("no trajectory: the navigation map uses floor points only")
    if config.dynamic_removal:
        assert poses is not None
        if len(cloud) == 0:
            raise ExportError("the crop box holds no points: nothing to export")
        origins = sensor_origins(cloud.time, poses[0], poses[1])
        with make_bar("dynamic removal", len(cloud), "rays") as advance:
            result = filters.dynamic_points(
                cloud.xyz,
                cloud.time,
                origins,
                params_from(config, filters.DynamicParams, prefix="dynamic_"),
                progress=advance,
            )
        del origins
        if config.dynamic_action == "classify":  # kept, labelled, and out of the maps below
            labels = np.asarray(extras.get("classification", np.zeros(len(cloud))), np.uint8)
            extras["classification"] = np.where(result.dynamic, DYNAMIC_CLASS, labels).astype(
                np.uint8
            )
            counts["dynamic_classified"] = int(result.dynamic.sum())
        else:
            select(~result.dynamic)
            counts["dynamic_removed"] = int(result.dynamic.sum())
        counts["dynamic_voxels"] = result.voxels_dynamic
        counts["dynamic_rays"] = result.rays_cast
    if config.remove_outliers and len(cloud):
        select(
            filters.statistical_inliers(
                cloud.xyz, neighbors=config.outlier_neighbors, std_ratio=config.outlier_std_ratio
            )
        )
        counts["after_outliers"] = len(cloud)
    if config.voxel > 0 and len(cloud):
        select(filters.voxel_representatives(cloud.xyz, config.voxel))
        counts["after_voxel"] = len(cloud)
    if len(cloud) == 0:
        raise ExportError("the filters removed every point: nothing to export")
    counts["output_points"] = len(cloud)
    if write_points:
        with make_bar(f"writing {output.name}", len(cloud), "points") as advance:
            write_cloud(
                output,
                cloud,
                fields=config.fields,
                chunk_points=config.chunk_points,
                extras=extras,
                progress=advance,
            )
    else:
        summary["output"] = None
    summary["counts"] = counts
    if config.dynamic_removal and config.dynamic_action == "classify":  # the maps: static only
        cloud = cloud.select(extras["classification"] != DYNAMIC_CLASS)
    if config.occupancy:
        summary["occupancy"] = _write_occupancy(
            cloud, config, poses, occupancy_stem or out_dir / "occupancy", warnings
        )
    if config.floor_ceiling:
        summary["floor_ceiling"] = _write_floor_ceiling(cloud, config, poses, out_dir)
    if config.trajectory_format != "none":
        assert poses is not None
        summary["trajectory"] = _write_trajectory(poses[0], config.trajectory_format, out_dir)
    summary["points_per_s"] = round(
        counts["output_points"] / max(time.perf_counter() - started, 1e-9)
    )
    summary["warnings"] = warnings
    return summary


def _default_output(source: Path, cloud_path: Path, fmt: str) -> Path:
    if source.is_dir():
        return source / f"map.{fmt}"
    out = cloud_path.with_suffix(f".{fmt}")
    return (
        out
        if out.resolve() != cloud_path.resolve()
        else cloud_path.with_name(f"{cloud_path.stem}_export.{fmt}")
    )


def _check_writable(path: Path) -> None:
    folder = path.parent if str(path.parent) else Path(".")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ExportError(f"cannot write {path}: {err.strerror or err}") from err
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ExportError(f"cannot write {path}: folder {folder} is not writable")
    if path.is_dir():
        raise ExportError(f"cannot write {path}: it is a folder")


def _load_poses(
    source: Path, trajectory_path: Path | None, rig_path: Path | None, warnings: list[str]
) -> Poses:
    """The survey trajectory and T_base_scanner (identity with a warning when no rig is found)."""
    folder = source if source.is_dir() else None
    if trajectory_path is None and folder is not None:
        trajectory_path = next(
            (folder / n for n in SURVEY_TRAJECTORIES if (folder / n).is_file()), None
        )
    if trajectory_path is None:
        raise InputError(
            "this needs the survey trajectory: pass --trajectory TUM (or a survey folder "
            f"holding {' or '.join(SURVEY_TRAJECTORIES)})"
        )
    trajectory = read_tum(trajectory_path)
    if rig_path is None and folder is not None and (folder / "rig.yaml").is_file():
        rig_path = folder / "rig.yaml"
    if rig_path is None:
        warnings.append("no rig given: scanner origins taken at base_link")
        return trajectory, np.eye(4), str(trajectory_path)
    rig = read_rig(rig_path)
    role = next((r for r in SCANNER_ROLES if r in rig.sensors), None)
    if role is None:
        warnings.append(f"{rig_path} has no scanner sensor: scanner origins taken at base_link")
        return trajectory, np.eye(4), str(trajectory_path)
    return trajectory, rig.sensor(role).T_base_sensor, str(trajectory_path)


def _write_occupancy(
    cloud: Cloud, config: ExportConfig, poses: Poses | None, stem: Path, warnings: list[str]
) -> Section:
    params = params_from(
        config,
        NavigationParams,
        resolution=config.occupancy_resolution,
        min_points=config.obstacle_min_points,
    )
    xyz = cloud.xyz
    bounds = _bounds(xyz)
    ray_map = None
    path_xy = None
    if poses is not None:
        path_xy = poses[0].translations[:, :2]
        if config.occupancy_rays:
            step = max(1, len(cloud) // MAX_FREE_SPACE_RAYS)
            try:
                origins_sub = sensor_origins(cloud.time[::step], poses[0], poses[1])
            except InputError as err:  # times that do not fit the trajectory: floor only
                warnings.append(f"navigation map without rays ({err})")
            else:
                ray_map = navigation_map(
                    xyz[::step],
                    replace(params, min_points=1),
                    origins=origins_sub,
                    bounds=bounds,
                )
    nav = navigation_map(xyz, params, bounds=bounds)
    data = nav.data.copy()
    if ray_map is not None:  # free space seen along rays, where the full map knows nothing
        data[(data == -1) & (ray_map.data == 0)] = 0
    grid = OccupancyGrid(data, nav.resolution, (nav.origin[0], nav.origin[1], 0.0))
    yaml_path, png = stem.with_suffix(".yaml"), stem.with_suffix(".png")
    with staged_outputs(stem.parent) as stage:  # the map's image, YAML and preview together
        write_map_server(stage / yaml_path.name, grid)
        write_png_preview(
            stage / png.name, grid, path_xy, title="navigation map (lasermap export-map)"
        )
    return {
        "yaml": str(yaml_path),
        "pgm": str(stem.with_suffix(".pgm")),
        "png": str(png),
        "resolution": nav.resolution,
        "floor_height": round(nav.floor_height, 4),
        "robot_height": config.robot_height,
        "step_height": config.step_height,
        "cells_occupied": int((data == 100).sum()),
        "cells_free": int((data == 0).sum()),
        "cells_unknown": int((data == -1).sum()),
        "free_from_rays": ray_map is not None,
    }


def _write_occupancy3d(
    cloud_path: Path, poses: Poses, config: ExportConfig, stem: Path, make_bar: ProgressFactory
) -> Section:
    """Two passes over the cloud file: the bounds (points within the longest ray of the
    walked path), then every point's ray into a `VoxelAccumulator`."""
    started = time.perf_counter()
    params = params_from(  # the sensor model stays OctoMap's
        config,
        Occupancy3dParams,
        prefix="occupancy3d_",
        l_hit=Occupancy3dParams.l_hit,
        l_miss=Occupancy3dParams.l_miss,
    )
    trajectory, T_base_sensor, _ = poses
    sensor = (trajectory.interpolate_matrices(trajectory.times) @ T_base_sensor)[:, :3, 3]
    lo, hi = sensor.min(axis=0) - 0.1, sensor.max(axis=0) + 0.1  # between two poses: bob, sway
    seen_lo, seen_hi, total = np.full(3, np.inf), np.full(3, -np.inf), 0
    for xyz, _ in read_point_chunks(cloud_path, config.chunk_points):
        ok = np.all(np.isfinite(xyz), axis=1)
        if ok.any():
            seen_lo = np.minimum(seen_lo, column_min(xyz[ok]))
            seen_hi = np.maximum(seen_hi, column_max(xyz[ok]))
        total += len(xyz)
    if total == 0 or not np.all(np.isfinite(seen_lo)):
        raise ExportError(f"{cloud_path} holds no points: no 3D occupancy")
    lo = np.minimum(lo, np.maximum(seen_lo, lo - params.max_range))
    hi = np.maximum(hi, np.minimum(seen_hi, hi + params.max_range))
    voxels = VoxelAccumulator.voxels_for(lo, hi, params.resolution)
    if voxels > config.occupancy3d_max_voxels:
        raise ExportError(
            f"the 3D occupancy grid would hold {voxels:,} voxels (over "
            f"{config.occupancy3d_max_voxels:,}): raise occupancy3d_resolution or lower "
            "occupancy3d_max_range"
        )
    grid_acc = VoxelAccumulator(lo, hi, params)
    cast_started = time.perf_counter()
    with make_bar("3D occupancy", total, "rays") as advance:
        for xyz, times in read_point_chunks(cloud_path, config.chunk_points):
            grid_acc.add(xyz, sensor_origins(times, trajectory, T_base_sensor))
            advance(len(xyz))
    grid = grid_acc.grid()
    write_started = time.perf_counter()
    paths = {
        "bt": stem.with_suffix(".bt"),
        "npz": stem.with_suffix(".npz"),
        "ply": stem.with_name(f"{stem.name}_occupied.ply"),
    }
    with staged_outputs(stem.parent) as stage:
        write_voxels_npz(stage / paths["npz"].name, grid)
        write_voxel_centres(stage / paths["ply"].name, grid)
        write_octomap(stage / paths["bt"].name, grid)
    return {
        **{k: str(v) for k, v in paths.items()},
        "resolution": grid.resolution,
        "origin": list(grid.origin),
        "shape": list(grid.state.shape),
        "rays": grid_acc.rays,
        **grid.counts(),
        "seconds": round(time.perf_counter() - started, 2),
        "cast_seconds": round(write_started - cast_started, 2),
        "write_seconds": round(time.perf_counter() - write_started, 2),
    }


def _write_floor_ceiling(
    cloud: Cloud, config: ExportConfig, poses: Poses | None, out_dir: Path
) -> Section:
    """The floor and ceiling grids on the navigation map's cells (same resolution, bounds)."""
    params = params_from(
        config,
        FloorCeilingParams,
        resolution=config.occupancy_resolution,
        ceiling_threshold=config.ceiling_threshold or config.robot_height,
        seed_tolerance=config.floor_tolerance,
    )
    path_xy = poses[0].translations[:, :2] if poses is not None else None
    grids = floor_ceiling(cloud.xyz, params, bounds=_bounds(cloud.xyz), path_xy=path_xy)
    out: Section = {"resolution": grids.resolution, "floor_height": round(grids.floor_height, 4)}
    with staged_outputs(out_dir) as stage:
        for name, heights in (("floor", grids.floor), ("ceiling", grids.ceiling)):
            write_height_grid(
                stage / f"{name}.yaml", heights, grids.resolution, grids.origin, what=name
            )
            out[name] = str(out_dir / f"{name}.yaml")
            out[f"{name}_cells"] = int(np.isfinite(heights).sum())
    headroom = grids.ceiling - grids.floor
    if np.isfinite(headroom).any():
        out["headroom_median"] = round(float(np.nanmedian(headroom)), 3)
    return out


def _bounds(xyz: F64) -> tuple[float, float, float, float]:
    lo = column_min(xyz[:, :2]) - 0.5
    hi = column_max(xyz[:, :2]) + 0.5
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


def _write_trajectory(trajectory: Trajectory, fmt: str, out_dir: Path) -> Section:
    if fmt == "kitti":
        path = write_kitti(out_dir / "trajectory_kitti.txt", trajectory)
        times = out_dir / "trajectory_kitti_times.txt"
        with atomic_path(times) as tmp:
            np.savetxt(tmp, trajectory.times, fmt="%.9f")
        return {"format": "kitti", "path": str(path), "times": str(times), "poses": len(trajectory)}
    path = write_tum(out_dir / "trajectory_export.tum", trajectory)
    return {"format": "tum", "path": str(path), "poses": len(trajectory)}
