"""Floor and ceiling grids of a cloud: paper 001's global map split into two horizontal grids.

Per 2D cell (``resolution`` m):

- the *floor* is the height of the lowest point of the cell, kept where it belongs to the
  floor the robot stands on: cells grow from seed cells (within ``seed_tolerance`` of the
  global floor estimate, and the cells under the walked path when it is given) into
  8-neighbours whose lowest point differs by at most ``step_height`` — so a ramp or a low
  step is followed, while a box top, a table top seen without the floor under it or a stair
  step higher than the robot can climb is not floor (NaN: no floor seen there);
- the *ceiling* is the lowest point more than ``ceiling_threshold`` above the cell's floor
  (the global floor where the cell has none): the lowest surface over the robot's band. In
  paper 001 the threshold decides which overhangs block the robot (a table top below it is
  an obstacle, above it the space under the table is passable). NaN where nothing is above.

Why: a navigation map of a floor that is not flat needs the floor height cell by cell, and a
planner or a 3D viewer wants the headroom (ceiling − floor) per cell.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from lasermap_cli.geometry.bounds import column_max, column_min
from lasermap_cli.maps.navigation import estimate_floor_height

__all__ = ["FloorCeiling", "FloorCeilingParams", "floor_ceiling", "grow_floor"]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class FloorCeilingParams:
    """Cell size, the highest step between neighbouring floor cells, the height over the floor
    above which a surface is ceiling, the floor z (None: estimated) and the seeds' tolerance,
    all in metres."""

    resolution: float = 0.05
    step_height: float = 0.1
    ceiling_threshold: float = 1.0
    floor_height: float | None = None
    seed_tolerance: float = 0.05


@dataclass(frozen=True)
class FloorCeiling:
    """(H, W) floor and ceiling heights (m, NaN unknown; row 0 = lowest y), cell size, the
    lower-left corner (x, y) and the global floor height."""

    floor: F64
    ceiling: F64
    resolution: float
    origin: tuple[float, float]
    floor_height: float


def floor_ceiling(
    xyz: F64,
    params: FloorCeilingParams = FloorCeilingParams(),
    *,
    bounds: tuple[float, float, float, float] | None = None,
    path_xy: F64 | None = None,
    margin: float = 0.5,
) -> FloorCeiling:
    """The floor and ceiling grids of ``xyz`` (map frame, z up) over ``bounds`` (xmin, ymin,
    xmax, ymax; default the cloud's plus ``margin``); ``path_xy`` adds seed cells."""
    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    res = float(params.resolution)
    if bounds is None:
        lo = column_min(xyz[:, :2]) - margin
        hi = column_max(xyz[:, :2]) + margin
    else:
        lo, hi = np.array(bounds[:2], float), np.array(bounds[2:], float)
    origin = np.floor(lo / res) * res
    w, h = (np.ceil((hi - origin) / res).astype(np.int64) + 1).tolist()
    ij = np.floor((xyz[:, :2] - origin) / res).astype(np.int64)
    inside = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
    flat = ij[inside, 1] * w + ij[inside, 0]
    z = xyz[inside, 2]
    cell_min = np.full(w * h, np.inf)
    np.minimum.at(cell_min, flat, z)
    cell_min = cell_min.reshape(h, w)
    global_floor = (
        estimate_floor_height(xyz) if params.floor_height is None else float(params.floor_height)
    )
    seeds = np.isfinite(cell_min) & (np.abs(cell_min - global_floor) <= params.seed_tolerance)
    if path_xy is not None and len(path_xy):
        p = np.floor((np.asarray(path_xy, np.float64) - origin) / res).astype(np.int64)
        ok = (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h)
        seeds[p[ok, 1], p[ok, 0]] = True
    floor = grow_floor(cell_min, seeds & np.isfinite(cell_min), params.step_height)
    reference = np.where(np.isfinite(floor), floor, global_floor).reshape(-1)
    above = z > reference[flat] + params.ceiling_threshold
    ceiling = np.full(w * h, np.inf)
    np.minimum.at(ceiling, flat[above], z[above])
    ceiling = np.where(np.isfinite(ceiling), ceiling, np.nan).reshape(h, w)
    return FloorCeiling(
        floor=floor,
        ceiling=ceiling,
        resolution=res,
        origin=(float(origin[0]), float(origin[1])),
        floor_height=global_floor,
    )


@njit(cache=True, nogil=True)
def _grow(cell_min: F64, seeds: NDArray[np.bool_], step: float, out: F64) -> None:
    h, w = cell_min.shape
    queue = np.empty((h * w, 2), np.int64)
    n = 0
    for r in range(h):
        for c in range(w):
            if seeds[r, c]:
                out[r, c] = cell_min[r, c]
                queue[n, 0], queue[n, 1] = r, c
                n += 1
    head = 0
    while head < n:
        r, c = queue[head, 0], queue[head, 1]
        head += 1
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if 0 <= rr < h and 0 <= cc < w and np.isnan(out[rr, cc]):
                    z = cell_min[rr, cc]
                    if np.isfinite(z) and abs(z - cell_min[r, c]) <= step:
                        out[rr, cc] = z
                        queue[n, 0], queue[n, 1] = rr, cc
                        n += 1


def grow_floor(cell_min: F64, seeds: NDArray[np.bool_], step_height: float) -> F64:
    """The floor cells of the (H, W) per-cell lowest heights ``cell_min`` (inf: empty) reached
    from ``seeds`` through 8-neighbours no more than ``step_height`` apart; NaN elsewhere.
    Breadth first, so the result does not depend on the order of the seeds."""
    out = np.full(cell_min.shape, np.nan)
    _grow(np.asarray(cell_min, np.float64), np.asarray(seeds, bool), float(step_height), out)
    return out
