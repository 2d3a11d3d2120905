"""2D occupancy grids: the `OccupancyGrid` record, ROS map_server PGM + YAML, PNG previews.

map_server convention (nav2_map_server / map_server ``trinary`` mode, ``negate: 0``): a pixel
value v gives occupancy p = (255 − v) / 255; p > occupied_thresh → occupied (100),
p < free_thresh → free (0), otherwise unknown (−1). We write occupied = 0, free = 254,
unknown = 205, the values ``map_saver`` writes. The PGM's first row is the top of the map
(highest y); `OccupancyGrid.data` row 0 is the lowest y (ROS ``nav_msgs/OccupancyGrid`` order).
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from lasermap_cli.errors import ExportError, InputError
from lasermap_cli.io.atomic import atomic_path, atomic_write_bytes, atomic_write_text

__all__ = [
    "FREE",
    "OCCUPIED",
    "UNKNOWN",
    "OccupancyGrid",
    "read_map_server",
    "write_map_server",
    "write_png_preview",
]

UNKNOWN, FREE, OCCUPIED = -1, 0, 100
_PGM_OCCUPIED, _PGM_FREE, _PGM_UNKNOWN = 0, 254, 205


@dataclass(frozen=True)
class OccupancyGrid:
    """(H, W) int8 cells (−1 unknown, 0 free, 100 occupied; row 0 = lowest y), cell size in m,
    and the pose (x, y, yaw) of the lower-left corner of cell (0, 0) in the map frame."""

    data: NDArray[np.int8]
    resolution: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        data = np.asarray(self.data)
        if data.ndim != 2 or data.size == 0:
            raise InputError(
                f"an occupancy grid needs a non-empty 2D array, got shape {data.shape}"
            )
        if not (self.resolution > 0 and math.isfinite(self.resolution)):
            raise InputError(f"grid resolution must be positive, got {self.resolution}")
        object.__setattr__(self, "data", data.astype(np.int8, copy=False))
        object.__setattr__(self, "origin", tuple(float(v) for v in self.origin))

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.data.shape[0]), int(self.data.shape[1]))

    @property
    def occupied(self) -> NDArray[np.bool_]:
        return self.data == OCCUPIED

    @property
    def free(self) -> NDArray[np.bool_]:
        return self.data == FREE

    @property
    def known(self) -> NDArray[np.bool_]:
        return self.data != UNKNOWN

    def cell_centres(self) -> NDArray[np.float64]:
        """(H, W, 2) xy of every cell centre in the map frame (yaw of the origin applied)."""
        h, w = self.shape
        u = (np.arange(w) + 0.5) * self.resolution
        v = (np.arange(h) + 0.5) * self.resolution
        uu, vv = np.meshgrid(u, v)
        c, s = math.cos(self.origin[2]), math.sin(self.origin[2])
        return np.stack(
            [self.origin[0] + c * uu - s * vv, self.origin[1] + s * uu + c * vv], axis=-1
        )

    def world_to_cell(self, xy: NDArray[np.float64]) -> NDArray[np.intp]:
        """(N, 2) integer (row, col) of points; may lie outside the grid."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        c, s = math.cos(self.origin[2]), math.sin(self.origin[2])
        dx, dy = xy[:, 0] - self.origin[0], xy[:, 1] - self.origin[1]
        u, v = c * dx + s * dy, -s * dx + c * dy
        return np.column_stack(
            [np.floor(v / self.resolution), np.floor(u / self.resolution)]
        ).astype(np.intp)


def _paths(path_yaml_or_stem: str | os.PathLike[str]) -> tuple[Path, Path]:
    p = Path(path_yaml_or_stem)
    stem = p.with_suffix("") if p.suffix.lower() in {".yaml", ".yml", ".pgm"} else p
    return stem.with_suffix(".yaml"), stem.with_suffix(".pgm")


def write_map_server(path_yaml_or_stem: str | os.PathLike[str], grid: OccupancyGrid) -> Path:
    """Write ``STEM.pgm`` (binary P5) and ``STEM.yaml`` as map_server loads them; returns the YAML."""
    yaml_path, pgm_path = _paths(path_yaml_or_stem)
    pixels = np.full(grid.shape, _PGM_UNKNOWN, dtype=np.uint8)
    pixels[grid.data == FREE] = _PGM_FREE
    pixels[grid.data == OCCUPIED] = _PGM_OCCUPIED
    h, w = grid.shape
    header = f"P5\n# lasermap occupancy, {grid.resolution:g} m/cell\n{w} {h}\n255\n".encode("ascii")
    atomic_write_bytes(pgm_path, header + np.flipud(pixels).tobytes())
    meta = {
        "image": pgm_path.name,
        "mode": "trinary",
        "resolution": float(grid.resolution),
        "origin": [float(v) for v in grid.origin],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    atomic_write_text(yaml_path, yaml.safe_dump(meta, sort_keys=False, default_flow_style=None))
    return yaml_path


def _read_pgm(path: Path) -> NDArray[np.uint8]:
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise InputError(f"cannot read map image {path}: {err.strerror or err}") from err
    # header: magic, width, height, maxval, separated by whitespace and # comments
    tokens: list[bytes] = []
    pos = 0
    while len(tokens) < 4:
        match = re.compile(rb"\s*(#[^\n]*\n\s*)*([^\s#]+)").match(raw, pos)
        if match is None:
            raise InputError(f"{path} is not a PGM image (truncated header)")
        tokens.append(match.group(2))
        pos = match.end()
    magic, width, height, maxval = tokens
    if magic not in {b"P5", b"P2"}:
        raise InputError(f"{path} is not a PGM image (magic {magic!r}; only P5/P2 are read)")
    try:
        w, h, m = int(width), int(height), int(maxval)
    except ValueError as err:
        raise InputError(f"{path}: malformed PGM header") from err
    if magic == b"P2":
        values = np.array(raw[pos:].split(), dtype=np.int64)
    else:
        body = raw[pos + 1 :]
        dtype = np.dtype(">u2") if m > 255 else np.dtype(np.uint8)
        values = np.frombuffer(body, dtype=dtype, count=min(w * h, len(body) // dtype.itemsize))
    if values.size != w * h:
        raise InputError(f"{path}: expected {w}×{h} pixels, found {values.size}")
    scaled = values.astype(np.float64) * (255.0 / m) if m != 255 else values.astype(np.float64)
    return np.clip(np.rint(scaled), 0, 255).astype(np.uint8).reshape(h, w)


def read_map_server(yaml_path: str | os.PathLike[str]) -> OccupancyGrid:
    """Read a map_server YAML and its PGM image into an `OccupancyGrid` (trinary semantics)."""
    yaml_path = Path(yaml_path)
    if not yaml_path.is_file():
        raise InputError(f"map file not found: {yaml_path}")
    try:
        meta: Any = yaml.safe_load(yaml_path.read_text())
    except yaml.YAMLError as err:
        raise InputError(f"{yaml_path}: not valid YAML ({err.__class__.__name__})") from err
    if not isinstance(meta, dict) or "image" not in meta or "resolution" not in meta:
        raise InputError(f"{yaml_path}: a map_server YAML needs 'image' and 'resolution'")
    image = Path(str(meta["image"]))
    if not image.is_absolute():
        image = yaml_path.parent / image
    if image.suffix.lower() != ".pgm":
        raise InputError(f"{yaml_path}: only PGM map images are read, got {image.name}")
    pixels = np.flipud(_read_pgm(image)).astype(np.float64)
    try:
        resolution = float(meta["resolution"])
        origin = [float(v) for v in meta.get("origin", [0.0, 0.0, 0.0])]
        negate = int(meta.get("negate", 0))
        occ_t = float(meta.get("occupied_thresh", 0.65))
        free_t = float(meta.get("free_thresh", 0.196))
    except (TypeError, ValueError) as err:
        raise InputError(f"{yaml_path}: malformed map metadata ({err})") from err
    if len(origin) != 3:
        raise InputError(f"{yaml_path}: origin must be [x, y, yaw]")
    p = pixels / 255.0 if negate else (255.0 - pixels) / 255.0
    data = np.full(pixels.shape, UNKNOWN, dtype=np.int8)
    data[p > occ_t] = OCCUPIED
    data[p < free_t] = FREE
    if str(meta.get("mode", "trinary")) == "scale":
        mid = (p >= free_t) & (p <= occ_t)
        data[mid] = np.rint(99.0 * (p[mid] - free_t) / (occ_t - free_t)).astype(np.int8)
    return OccupancyGrid(data=data, resolution=resolution, origin=(origin[0], origin[1], origin[2]))


def write_png_preview(
    path: str | os.PathLike[str],
    grid: OccupancyGrid,
    trajectory_xy: NDArray[np.float64] | None = None,
    *,
    title: str | None = None,
) -> Path:
    """A PNG of the grid (grey unknown, white free, black occupied) with an optional path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shade = np.full(grid.shape, 0.75)
    shade[grid.data == FREE] = 1.0
    shade[grid.data == OCCUPIED] = 0.0
    middle = (grid.data > 0) & (grid.data < 100)
    shade[middle] = 1.0 - grid.data[middle] / 100.0
    h, w = grid.shape
    x0, y0 = grid.origin[0], grid.origin[1]
    extent = (x0, x0 + w * grid.resolution, y0, y0 + h * grid.resolution)
    fig, ax = plt.subplots(figsize=(10, 10 * h / max(w, 1) + 0.5), dpi=120)
    try:
        ax.imshow(
            shade,
            cmap="gray",
            vmin=0,
            vmax=1,
            origin="lower",
            extent=extent,
            interpolation="nearest",
        )
        if trajectory_xy is not None and len(trajectory_xy):
            xy = np.asarray(trajectory_xy, dtype=np.float64)
            ax.plot(xy[:, 0], xy[:, 1], color="tab:red", linewidth=1.0)
            ax.plot(xy[:1, 0], xy[:1, 1], "o", color="tab:green", markersize=5)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal")
        if title:
            ax.set_title(title)
        fig.tight_layout()
        with atomic_path(path, suffix=".png") as tmp:
            fig.savefig(tmp, format="png")
    except OSError as err:
        raise ExportError(f"cannot write {path}: {err.strerror or err}") from err
    finally:
        plt.close(fig)
    return Path(path)
