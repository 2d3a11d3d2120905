"""Height grids (a floor or a ceiling per 2D cell) as a 16-bit PGM + YAML, map_server style.

The image is a binary P5 PGM with maxval 65535 (big-endian, as the PGM format says), first row
the top of the map (highest y), like `io.grids`. A pixel value v is a height

    z = height_offset + (v − 1) · height_scale      (v = 0: unknown)

in metres in the map frame; ``height_scale`` is 1 mm, so heights within 65.5 m of the offset
are kept to 0.5 mm. The YAML holds ``image``, ``resolution``, ``origin`` (x, y, yaw of the
lower-left corner, as map_server's), ``height_offset``, ``height_scale`` and ``unknown_value``.
Why this form: it opens in any image viewer and beside the occupancy map in the same tools,
with no float-TIFF dependency.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray

from lasermap_cli.errors import InputError
from lasermap_cli.io.atomic import atomic_write_bytes, atomic_write_text

__all__ = ["HEIGHT_SCALE", "read_height_grid", "write_height_grid"]

HEIGHT_SCALE = 0.001  # metres per grey level
_HEADER = re.compile(rb"P5\s+(?:#[^\n]*\n\s*)*(\d+)\s+(\d+)\s+(\d+)\s")


def write_height_grid(
    path_yaml_or_stem: str | os.PathLike[str],
    heights: NDArray[np.float64],
    resolution: float,
    origin: tuple[float, float],
    *,
    what: str = "height",
) -> Path:
    """Write STEM.pgm and STEM.yaml for the (H, W) ``heights`` (m, NaN unknown; row 0 =
    lowest y); returns the YAML path."""
    stem = Path(path_yaml_or_stem).with_suffix("")
    heights = np.asarray(heights, np.float64)
    known = np.isfinite(heights)
    offset = float(np.floor(heights[known].min() * 1000.0) / 1000.0) if known.any() else 0.0
    levels = np.zeros(heights.shape, np.uint16)
    levels[known] = np.clip(np.rint((heights[known] - offset) / HEIGHT_SCALE) + 1, 1, 65535)
    h, w = heights.shape
    header = f"P5\n# lasermap {what}, {resolution:g} m/cell\n{w} {h}\n65535\n".encode("ascii")
    pgm = stem.with_suffix(".pgm")
    atomic_write_bytes(pgm, header + np.flipud(levels).astype(">u2").tobytes())
    meta = {
        "image": pgm.name,
        "resolution": float(resolution),
        "origin": [float(origin[0]), float(origin[1]), 0.0],
        "height_offset": offset,
        "height_scale": HEIGHT_SCALE,
        "unknown_value": 0,
    }
    text = f"# lasermap {what} grid: z = height_offset + (v - 1) * height_scale, v = 0 unknown\n"
    yaml_path = stem.with_suffix(".yaml")
    atomic_write_text(yaml_path, text + yaml.safe_dump(meta, sort_keys=False))
    return yaml_path


def read_height_grid(
    path_yaml: str | os.PathLike[str],
) -> tuple[NDArray[np.float64], float, tuple[float, float]]:
    """(heights (H, W) with NaN unknown, resolution, origin xy) of a `write_height_grid` pair."""
    path = Path(path_yaml)
    try:
        meta = yaml.safe_load(path.read_text())
        data = (path.parent / meta["image"]).read_bytes()
        header = _HEADER.match(data)
        if header is None:
            raise ValueError("not a binary PGM (P5)")
        w, h, maxval = (int(v) for v in header.groups())
        raw = data[header.end() :]
    except (OSError, KeyError, ValueError, IndexError, TypeError, yaml.YAMLError) as err:
        raise InputError(f"cannot read height grid {path}: {err}") from err
    if maxval != 65535 or len(raw) < 2 * w * h:
        raise InputError(f"{path}: not a 16-bit height grid ({w}x{h}, maxval {maxval})")
    levels = np.flipud(np.frombuffer(raw[: 2 * w * h], ">u2").reshape(h, w)).astype(np.float64)
    heights = np.where(
        levels > 0, meta["height_offset"] + (levels - 1) * meta["height_scale"], np.nan
    )
    origin = meta["origin"]
    return heights, float(meta["resolution"]), (float(origin[0]), float(origin[1]))
