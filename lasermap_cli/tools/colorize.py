"""The work of ``lasermap colorize``: a finished run's cloud coloured from a camera in its log.

Beside the stages (like `lasermap_cli.tools.rgbd`): it reads ``OUT/cloud.laz`` and
``OUT/trajectory.tum`` (the log named in ``OUT/report.json`` unless one is given), the camera's
CameraInfo and its extrinsic from the log's tf (``base_frame → optical frame``), streams the
images through `lasermap_cli.colour.Colourizer` and writes the cloud with RGB (LAS point
format 7 with 16-bit colours, PLY with 8-bit ``red/green/blue``) plus ``colour_views``: how
many images a point's colour blends (0: none, its RGB is 0).
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lasermap_cli.colour import Colourizer, ColourParams
from lasermap_cli.errors import InputError, LogError, StageError
from lasermap_cli.io.atomic import check_output_file
from lasermap_cli.io.clouds import DEFAULT_FIELDS, cloud_format, read_cloud_fields, write_cloud
from lasermap_cli.io.images import (
    COMPRESSED_IMAGE,
    IMAGE,
    camera_info_topic,
    colour_images,
    read_camera_info,
)
from lasermap_cli.io.logs import open_log
from lasermap_cli.io.rig import read_rig
from lasermap_cli.io.trajectories import read_tum

__all__ = ["ColorizeResult", "colorize_run", "run_log"]

logger = logging.getLogger(__name__)
CLOUD = "cloud.laz"
TRAJECTORY = "trajectory.tum"


@dataclass(frozen=True)
class ColorizeResult:
    """Figures of one colouring (the command prints them)."""

    out: Path
    points: int
    coloured: int
    images: int
    offered: int
    occluded: int
    colour_s: float
    camera_frame: str


def run_log(out_dir: Path) -> Path:
    """The log a run directory was made from, as its report.json records it."""
    report = out_dir / "report.json"
    try:
        document: Any = json.loads(report.read_text())
    except FileNotFoundError as err:
        raise InputError(f"{report} not found; pass --log") from err
    except (OSError, ValueError) as err:
        raise InputError(f"{report} is not a readable report ({err}); pass --log") from err
    sections = document.get("stages", document) if isinstance(document, dict) else {}
    for name in ("refine", "unwind", "calibrate", "slam2d", *sections):
        section = sections.get(name) if isinstance(sections, dict) else None
        if isinstance(section, dict) and isinstance(section.get("log"), str):
            return Path(section["log"])
    raise InputError(f"{report} names no log; pass --log")


def _check_inputs(out_dir: Path) -> tuple[Path, Path]:
    cloud, trajectory = out_dir / CLOUD, out_dir / TRAJECTORY
    missing = [p.name for p in (cloud, trajectory) if not p.is_file()]
    if missing:
        raise InputError(
            f"{out_dir} is not a finished run: {', '.join(missing)} missing "
            "(run `lasermap run` first)"
        )
    return cloud, trajectory


def colorize_run(
    out_dir: Path,
    *,
    camera_topic: str,
    output: Path | None = None,
    log_path: Path | None = None,
    rig: Path | None = None,
    camera_info: str | None = None,
    params: ColourParams | None = None,
    progress: Callable[[int], None] | None = None,
) -> ColorizeResult:
    """Colour ``out_dir``'s cloud from ``camera_topic`` and write it to ``output`` (default
    ``out_dir/cloud_rgb.laz``); see the module docstring."""
    cloud_path, trajectory_path = _check_inputs(out_dir)
    output = output if output is not None else out_dir / "cloud_rgb.laz"
    fmt = cloud_format(output)
    check_output_file(output)
    log_path = log_path if log_path is not None else run_log(out_dir)
    base_frame = read_rig(rig).base_frame if rig is not None else "base_link"
    trajectory = read_tum(trajectory_path)
    cloud, extras = read_cloud_fields(cloud_path)
    with open_log(log_path) as log:
        topic = log.topic(camera_topic, (IMAGE, COMPRESSED_IMAGE))
        if topic.count == 0:
            raise LogError(f"{log.path.name}: topic {camera_topic} holds no image")
        info = read_camera_info(log, camera_info_topic(log, camera_topic, camera_info))
        T_base_optical = log.extrinsic(base_frame, info.frame_id)
        if T_base_optical is None:
            raise LogError(
                f"{log.path.name}: no transform {base_frame} → {info.frame_id} in the log's tf "
                "(the camera's mount)"
            )
        colourizer = Colourizer(
            cloud.xyz, cloud.time, info, T_base_optical, trajectory, params or ColourParams()
        )
        start = time.perf_counter()
        for image in colour_images(log, camera_topic):
            colourizer.add(image)
            if progress is not None:
                progress(1)
        spent = time.perf_counter() - start
    result = colourizer.result()
    if result.images == 0:
        raise StageError(
            f"no image of {camera_topic} lies within the trajectory "
            f"({trajectory.start:.3f}–{trajectory.end:.3f} s)"
        )
    # LAS colours are 16-bit (255 → 65535); PLY keeps 8-bit
    rgb = result.rgb.astype(np.uint16) * np.uint16(257) if fmt in ("las", "laz") else result.rgb
    extras = dict(extras)
    extras.update(red=rgb[:, 0], green=rgb[:, 1], blue=rgb[:, 2], colour_views=result.views)
    write_cloud(output, cloud, fields=DEFAULT_FIELDS, extras=extras)
    coloured = int(result.coloured.sum())
    logger.info("coloured %d of %d points from %d images", coloured, len(cloud), result.images)
    return ColorizeResult(
        out=output,
        points=len(cloud),
        coloured=coloured,
        images=result.images,
        offered=result.offered,
        occluded=result.occluded,
        colour_s=spent,
        camera_frame=info.frame_id,
    )
