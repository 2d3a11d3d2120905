"""`lasermap surfel-map`: a survey's cloud to a surfel map (PLY) and, on request, the navigation
map derived from it, in one streaming pass over the cloud.

Reads the cloud chunk by chunk (`read_point_chunks`), places the scanner at each point's time
on the trajectory (`sensor_origins`, the rig's mount when a rig file is found) so the view
directions are known, accumulates the voxel sums (`SurfelAccumulator`: memory grows with the
voxels, not the points), then writes the surfels (`write_surfels`) and the navigation map
(`surfel_navigation_map` → map_server PGM + YAML + PNG preview). Every file is written
atomically; inputs and outputs are checked before the pass.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.errors import InputError, StageError
from lasermap_cli.geometry.origins import sensor_origins
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.atomic import check_output_dir, check_output_file, staged_outputs
from lasermap_cli.io.clouds import read_point_chunks
from lasermap_cli.io.grids import OccupancyGrid, write_map_server, write_png_preview
from lasermap_cli.io.rig import read_rig
from lasermap_cli.io.surfels import write_surfels
from lasermap_cli.io.trajectories import read_tum
from lasermap_cli.maps.surfel_navigation import SurfelNavigationParams, surfel_navigation_map
from lasermap_cli.surfels import SurfelAccumulator, SurfelMap, SurfelParams, surfels_from_sums

__all__ = ["SURFELS_NAME", "SurfelInputs", "make_surfel_map", "surfel_inputs"]

logger = logging.getLogger(__name__)

SURFELS_NAME = "surfels.ply"
SURVEY_CLOUDS = ("cloud.laz", "cloud_unwound.laz")
SURVEY_TRAJECTORIES = ("trajectory.tum", "trajectory_2d.tum")
SCANNER_ROLES = ("scanner", "actuated")
CHUNK_POINTS = 2_000_000

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class SurfelInputs:
    """The files a surfel map is built from, resolved and checked."""

    cloud: Path
    trajectory: Path
    rig: Path | None
    output: Path
    points: int | None  # from a LAS/LAZ header (for a progress bar); None for other formats


def surfel_inputs(
    source: Path,
    *,
    output: Path | None = None,
    trajectory: Path | None = None,
    rig: Path | None = None,
) -> SurfelInputs:
    """The cloud, trajectory, rig and output for ``source`` (a survey folder: OUT/cloud.laz,
    else cloud_unwound.laz, with OUT/trajectory.tum and OUT/rig.yaml; or a cloud file, which
    needs ``trajectory``); `InputError` for what is missing."""
    if source.is_dir():
        cloud = next((source / n for n in SURVEY_CLOUDS if (source / n).is_file()), None)
        if cloud is None:
            raise InputError(
                f"{source} holds no cloud ({' or '.join(SURVEY_CLOUDS)}); run unwind/refine first"
            )
        if trajectory is None:
            trajectory = next(
                (source / n for n in SURVEY_TRAJECTORIES if (source / n).is_file()), None
            )
        if rig is None and (source / "rig.yaml").is_file():
            rig = source / "rig.yaml"
        default_output = source / SURFELS_NAME
    elif source.is_file():
        cloud = source
        default_output = source.with_name(f"{source.stem}_surfels.ply")
    else:
        raise InputError(f"no such survey folder or cloud file: {source}")
    if trajectory is None:
        raise InputError(
            f"{source}: the view directions need the survey trajectory: pass --trajectory TUM "
            f"(or a survey folder holding {' or '.join(SURVEY_TRAJECTORIES)})"
        )
    for what, path in (("trajectory", trajectory), ("rig", rig)):
        if path is not None and not path.is_file():
            raise InputError(f"{what} file not found: {path}")
    return SurfelInputs(cloud, trajectory, rig, output or default_output, _point_count(cloud))


def _point_count(path: Path) -> int | None:
    """The point count a LAS/LAZ header states (None elsewhere, or where it cannot be read:
    the pass itself reports a broken file)."""
    if path.suffix.lower() not in (".las", ".laz"):
        return None
    import laspy

    try:
        with laspy.open(path) as reader:
            return int(reader.header.point_count)
    except (OSError, ValueError, laspy.errors.LaspyException):
        return None


def make_surfel_map(
    inputs: SurfelInputs,
    params: SurfelParams = SurfelParams(),
    *,
    nav_stem: Path | None = None,
    nav_params: SurfelNavigationParams = SurfelNavigationParams(),
    chunk_points: int = CHUNK_POINTS,
    progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Build and write the surfel map of ``inputs`` (and the navigation map at ``nav_stem``
    .pgm/.yaml/.png); returns a summary (counts, seconds, paths, warnings)."""
    check_output_file(inputs.output)
    if nav_stem is not None:
        check_output_dir(nav_stem.parent if str(nav_stem.parent) else Path("."))
    warnings: list[str] = []
    trajectory = read_tum(inputs.trajectory)
    T_base_scanner = _scanner_mount(inputs.rig, warnings)
    started = time.perf_counter()
    acc = SurfelAccumulator(params.voxel_size)
    for xyz, times in read_point_chunks(inputs.cloud, chunk_points):
        finite = np.isfinite(xyz).all(axis=1) & np.isfinite(times)
        xyz, times = xyz[finite], times[finite]
        acc.add(xyz, sensor_origins(times, trajectory, T_base_scanner))
        if progress is not None:
            progress(len(finite))
    if acc.points == 0:
        raise InputError(f"{inputs.cloud} holds no points: no surfel map")
    accumulated = time.perf_counter() - started
    surfels = surfels_from_sums(acc.sums, params)
    if len(surfels) == 0:
        raise StageError(
            f"no voxel of {params.voxel_size:g} m holds {params.min_points} points: "
            "no surfel map (try a larger --voxel)"
        )
    built = time.perf_counter() - started
    write_surfels(inputs.output, surfels)
    summary: dict[str, Any] = {
        "input": str(inputs.cloud),
        "trajectory": str(inputs.trajectory),
        "output": str(inputs.output),
        "voxel_size": params.voxel_size,
        "points": acc.points,
        "voxels": len(acc.sums),
        "surfels": len(surfels),
        "planarity_0.5_share": round(float(np.mean(surfels.planarity >= 0.5)), 4),
        "accumulate_s": round(accumulated, 3),
        "build_s": round(built, 3),
    }
    if nav_stem is not None:
        summary["navigation"] = _write_navigation(surfels, trajectory, nav_params, nav_stem)
    summary["total_s"] = round(time.perf_counter() - started, 3)
    summary["warnings"] = warnings
    return summary


def _scanner_mount(rig_path: Path | None, warnings: list[str]) -> F64:
    """T_base_scanner of the rig's 3D sensor; identity (with a warning) without one."""
    if rig_path is None:
        warnings.append("no rig given: scanner origins taken at base_link")
        return np.eye(4)
    rig = read_rig(rig_path)
    role = next((r for r in SCANNER_ROLES if r in rig.sensors), None)
    if role is None:
        warnings.append(f"{rig_path} has no scanner sensor: scanner origins taken at base_link")
        return np.eye(4)
    return np.asarray(rig.sensor(role).T_base_sensor, np.float64)


def _write_navigation(
    surfels: SurfelMap, trajectory: Trajectory, params: SurfelNavigationParams, stem: Path
) -> dict[str, Any]:
    nav = surfel_navigation_map(surfels, trajectory.translations, params)
    grid = OccupancyGrid(nav.data, nav.resolution, (nav.origin[0], nav.origin[1], 0.0))
    yaml_path, png = stem.with_suffix(".yaml"), stem.with_suffix(".png")
    folder = stem.parent if str(stem.parent) else Path(".")
    with staged_outputs(folder) as stage:  # image, YAML and preview appear together
        write_map_server(stage / yaml_path.name, grid)
        write_png_preview(
            stage / png.name,
            grid,
            trajectory.translations[:, :2],
            title="navigation map from surfels (lasermap surfel-map)",
        )
    return {
        "yaml": str(yaml_path),
        "pgm": str(stem.with_suffix(".pgm")),
        "png": str(png),
        "resolution": nav.resolution,
        "floor_height": round(nav.floor_height, 4),
        "surfels_reached": nav.reached,
        "border_columns": nav.border,
        "cells_free": int((nav.data == 0).sum()),
        "cells_occupied": int((nav.data == 100).sum()),
        "cells_unknown": int((nav.data == -1).sum()),
    }
