"""Navigation maps from a 3D cloud: obstacles in the robot's height band over the floor.

A cell (``resolution`` m) is

- *occupied* when at least ``min_points`` points lie in the band
  ``(floor + step_height, floor + robot_height]`` above the cell's floor — something the robot
  can neither drive over (higher than a step) nor pass under (lower than its height);
- *free* when it holds floor points (within ``floor_tolerance`` of its floor) and no obstacle,
  or (with sensor origins given) when a ray to a band or floor point crosses it *within the
  band*: from where the ray comes down below ``floor + robot_height`` to its end (a ray that
  passes over a low wall does not free the wall or what lies before it);
- *unknown* otherwise.

The floor of a cell is the lowest point of the cells in a sliding window (``floor_window``
cells square) when that lies within ``max_floor_step`` of the global floor estimate, else
the global floor: a sliding-window floor grid, as in floor/ceiling height maps. So the area
under a table whose top is above the robot's height stays navigable, a table top below it is an
obstacle, and a ceiling never enters the band. The global floor height is the densest 2 cm bin
of the per-cell minimum heights (the floor dominates the lowest points of an indoor survey).

With ``follow_floor`` the floor of a cell is its own lowest point wherever that joins the
floor through neighbours no more than ``step_height`` apart (`floor_ceiling.grow_floor`), so a
ramp or a floor of several low steps is followed instead of being cut at ``max_floor_step``;
the sliding window fills the cells it does not reach.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from lasermap_cli.geometry.bounds import column_max, column_min
from lasermap_cli.maps.raycast import cells_bound_2d, walk_cells_2d

__all__ = ["NavigationMap", "NavigationParams", "estimate_floor_height", "navigation_map"]

F64 = NDArray[np.float64]
UNKNOWN, FREE, OCCUPIED = -1, 0, 100


@dataclass(frozen=True)
class NavigationParams:
    """The robot and the floor (see the module docstring): cell size, heights and tolerances in
    metres, ``floor_height`` None to estimate it, the floor window in cells, the fewest band
    points that make an obstacle, and whether the floor is grown cell by cell (a ramp)."""

    resolution: float = 0.05
    robot_height: float = 1.0
    step_height: float = 0.1
    floor_height: float | None = None
    floor_tolerance: float = 0.05
    max_floor_step: float = 0.15
    floor_window: int = 5
    min_points: int = 2
    follow_floor: bool = False


@dataclass(frozen=True)
class NavigationMap:
    """(H, W) int8 states (−1/0/100, row 0 = lowest y), lower-left corner ``origin`` (x, y),
    and the per-cell floor height (NaN where none was seen) and obstacle point counts."""

    data: NDArray[np.int8]
    resolution: float
    origin: tuple[float, float]
    floor_height: float
    cell_floor: F64
    obstacle_points: NDArray[np.int64]


def _cell_index(
    xy: F64, resolution: float, bounds: tuple[float, float, float, float] | None, margin: float
) -> tuple[NDArray[np.int64], NDArray[np.int64], F64, int, int]:
    if bounds is None:
        lo = column_min(xy) - margin
        hi = column_max(xy) + margin
    else:
        lo, hi = np.array(bounds[:2], float), np.array(bounds[2:], float)
    origin = np.floor(lo / resolution) * resolution
    w, h = (np.ceil((hi - origin) / resolution).astype(np.int64) + 1).tolist()
    ij = np.floor((xy - origin) / resolution).astype(np.int64)
    return ij[:, 0], ij[:, 1], origin, int(w), int(h)


def estimate_floor_height(xyz: F64, *, resolution: float = 0.25, bin_size: float = 0.02) -> float:
    """Floor height: the densest ``bin_size`` bin of per-cell (``resolution``) minimum z."""
    if len(xyz) == 0:
        return 0.0
    ij = np.floor(xyz[:, :2] / resolution).astype(np.int64)
    ij -= column_min(ij)
    columns = int(ij[:, 1].max()) + 1
    key = ij[:, 0] * columns + ij[:, 1]
    cells = (int(ij[:, 0].max()) + 1) * columns
    if cells <= 50_000_000:  # a table of cells: linear time (the sort took 1.8 s on 14.5 M)
        lowest = np.full(cells, np.inf)
        np.minimum.at(lowest, key, xyz[:, 2])
        minima = lowest[np.isfinite(lowest)]
    else:
        order = np.argsort(key, kind="stable")
        key_sorted = key[order]
        starts = np.flatnonzero(np.r_[True, key_sorted[1:] != key_sorted[:-1]])
        minima = np.minimum.reduceat(xyz[order, 2], starts)
    lo = float(minima.min())
    bins = np.floor((minima - lo) / bin_size).astype(np.int64)
    counts = np.bincount(bins)
    best = int(np.argmax(counts))
    in_bin = minima[bins == best]
    return float(np.median(in_bin))


def navigation_map(
    xyz: F64,
    params: NavigationParams = NavigationParams(),
    *,
    origins: F64 | None = None,
    bounds: tuple[float, float, float, float] | None = None,
    margin: float = 0.5,
) -> NavigationMap:
    """Navigation map of the cloud ``xyz`` (map frame, z up); see the module docstring.

    ``origins`` (optional, (N, 3), the sensor position of every point) adds free space along
    the rays projected into the plane, up to the cell before the point's own cell, for points in
    the band or on the floor.
    """
    from scipy.ndimage import minimum_filter

    resolution, robot_height, step_height = (
        params.resolution,
        params.robot_height,
        params.step_height,
    )
    floor_height, floor_tolerance = params.floor_height, params.floor_tolerance
    max_floor_step, floor_window, min_points = (
        params.max_floor_step,
        params.floor_window,
        params.min_points,
    )

    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    floor = estimate_floor_height(xyz) if floor_height is None else float(floor_height)
    ix, iy, origin, w, h = _cell_index(xyz[:, :2], resolution, bounds, margin)
    inside = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
    flat = iy * w + ix
    z = xyz[:, 2]
    # per-cell lowest point near the floor, then the sliding-window minimum
    near = inside & (z <= floor + max_floor_step) & (z >= floor - max_floor_step)
    cell_min = np.full(w * h, np.inf)
    np.minimum.at(cell_min, flat[near], z[near])
    window = minimum_filter(cell_min.reshape(h, w), size=max(int(floor_window), 1), mode="nearest")
    local_floor = np.where(np.isfinite(window), window, floor).reshape(-1)
    if params.follow_floor:
        from lasermap_cli.maps.floor_ceiling import grow_floor

        lowest = np.full(w * h, np.inf)
        np.minimum.at(lowest, flat[inside], z[inside])
        seeds = np.isfinite(lowest) & (np.abs(lowest - floor) <= floor_tolerance)
        grown = grow_floor(lowest.reshape(h, w), seeds.reshape(h, w), step_height).reshape(-1)
        local_floor = np.where(np.isfinite(grown), grown, local_floor)
    point_floor = local_floor[np.where(inside, flat, 0)]
    rel = z - point_floor
    band = inside & (rel > step_height) & (rel <= robot_height)
    on_floor = inside & (np.abs(z - point_floor) <= floor_tolerance)
    obstacle = np.bincount(flat[band], minlength=w * h)
    floor_count = np.bincount(flat[on_floor], minlength=w * h)
    data = np.full(w * h, UNKNOWN, np.int8)
    data[floor_count > 0] = FREE
    if origins is not None:
        origins = np.asarray(origins, np.float64).reshape(-1, 3)
        use = np.flatnonzero(band | on_floor)
        start = _band_entry(origins[use], xyz[use], point_floor[use] + robot_height)
        g0 = (start - origin) / resolution
        g1 = (xyz[use, :2] - origin) / resolution
        _free_along_rays(g0, g1, data.reshape(h, w))
    data[obstacle >= max(int(min_points), 1)] = OCCUPIED
    cell_floor = np.where(np.isfinite(cell_min), cell_min, np.nan).reshape(h, w)
    return NavigationMap(
        data=data.reshape(h, w),
        resolution=float(resolution),
        origin=(float(origin[0]), float(origin[1])),
        floor_height=floor,
        cell_floor=cell_floor,
        obstacle_points=obstacle.reshape(h, w),
    )


def _band_entry(origins: F64, ends: F64, top: F64) -> F64:
    """Where each ray (sensor → a band or floor point) comes down into the robot's height band
    (below ``top``), in the plane: only that part of it shows the band free. A ray that passes
    over a wall lower than the sensor enters the band behind the wall, so the wall's cells and
    those before it are not freed by it."""
    z0, z1 = origins[:, 2], ends[:, 2]
    drop = np.maximum(z0 - z1, 1e-12)
    t = np.clip(np.where(z0 > top, (z0 - top) / drop, 0.0), 0.0, 1.0)
    return origins[:, :2] + t[:, None] * (ends[:, :2] - origins[:, :2])


@njit(cache=True, nogil=True)
def _free_along_rays(g0: F64, g1: F64, data: NDArray[np.int8]) -> None:
    """Every unknown cell of the (H, W) ``data`` that a segment ``g0 → g1`` (cell units) passes
    before its last cell becomes free (`walk_cells_2d`)."""
    h, w = data.shape
    cells = np.empty((cells_bound_2d(g0, g1), 2), np.int64)
    for k in range(len(g0)):
        n = walk_cells_2d(g0[k, 0], g0[k, 1], g1[k, 0], g1[k, 1], cells)
        for j in range(n - 1):
            ix, iy = cells[j, 0], cells[j, 1]
            if 0 <= ix < w and 0 <= iy < h and data[iy, ix] == UNKNOWN:
                data[iy, ix] = FREE
