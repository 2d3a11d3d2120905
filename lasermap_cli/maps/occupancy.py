"""Hit/miss occupancy grids from the 2D profiler and a trajectory (planar projection).

Every beam is walked through the grid cell by cell (`lasermap_cli.maps.raycast.walk_cells_2d`,
Amanatides & Woo 1987): the cells it passes are *misses*, the cell of its end point a *hit*. A
cell's occupancy is ``p = hits / (hits + misses)``; three states: unknown (no observation),
occupied (``p > occupied_threshold``), free (otherwise), with the noise fringe of surfaces left
unknown (`occupancy_states`, ``sharpen``).

Misses stop short of the hit (paper 003's "misses only up to the hit, minus a margin"): a beam
that meets a wall at a grazing angle θ runs inside the wall's own cells for about a cell / sin θ
before it ends, and counted as misses there it erases the wall that its neighbours hit (a
corridor wall seen along its length kept a third of its cells). So a return's misses end where
the beam comes within ``surface_margin`` (perpendicular to the surface, one cell by default) of
the surface it hit: ``surface_margin / sin θ`` before the end, at most `MAX_MISS_MARGIN`, with θ
from the neighbouring returns of the same scan (`sin_incidence`).

Ranges follow REP 117: a finite range inside [range_min, range_max) is a return; ``+inf`` (and
a finite range at or beyond ``range_max``) means nothing within range. Such a no-return carves
nothing by default: glass, black and specular surfaces return nothing too, and a beam carved to
its maximum range would free the cells behind them. ``no_return_free`` (a range, m) carves it up
to that range for a sensor whose no-returns are known to mean open space. NaN and ``-inf`` are
ignored.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.records import LaserScan
from lasermap_cli.maps.raycast import cells_bound_2d, walk_cells_2d

__all__ = [
    "MAX_MISS_MARGIN",
    "HitMissGrid",
    "PlanarRays",
    "count_hits_misses",
    "occupancy_states",
    "profiler_occupancy",
    "profiler_rays",
    "sin_incidence",
]

F64 = NDArray[np.float64]
UNKNOWN, FREE, OCCUPIED = -1, 0, 100
MAX_MISS_MARGIN = 0.5  # m: the longest stretch before a hit left without misses (θ → 0)


class PlanarRays(NamedTuple):
    """Beams in the map plane: (M, 2) sensor and end xy, (M,) return flags and the sine of
    each return's incidence on the surface it hit (1 for no-returns and isolated returns)."""

    starts: F64
    ends: F64
    hit: NDArray[np.bool_]
    sin_incidence: F64


@dataclass(frozen=True)
class HitMissGrid:
    """Hit and miss counts on an (H, W) grid; row 0 is the lowest y (ROS order).

    ``origin`` is the xy of the lower-left corner of cell (0, 0) in metres; ``hit_sum`` the
    per-cell sum of the hit end points (relative to ``origin``) for sub-cell surface estimates.
    """

    hits: NDArray[np.int64]
    misses: NDArray[np.int64]
    resolution: float
    origin: tuple[float, float]
    hit_sum: F64 | None = None  # (H, W, 2) sum of hit positions relative to origin, m

    @property
    def probability(self) -> F64:
        """hits / (hits + misses); NaN where never observed."""
        total = self.hits + self.misses
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(total > 0, self.hits / np.maximum(total, 1), np.nan)


def profiler_rays(
    scans: Sequence[LaserScan],
    trajectory: Trajectory,
    T_base_profiler: F64,
    *,
    no_return_free: float | None = None,
    max_range: float | None = None,
    time_offset: float = 0.0,
) -> PlanarRays:
    """Planar beams of ``scans`` in the map frame (`PlanarRays`).

    Every beam uses the pose ``T_map_base`` interpolated at its own time (stamp + i ·
    time_increment + ``time_offset``) composed with ``T_base_profiler``; beams outside the
    trajectory's time span are dropped. ``max_range`` clips rays (hits beyond it become free
    rays of that length).
    """
    starts: list[F64] = []
    ends: list[F64] = []
    hits: list[NDArray[np.bool_]] = []
    sines: list[F64] = []
    batch: list[LaserScan] = []

    def flush() -> None:
        if not batch:
            return
        times = np.concatenate([s.beam_times for s in batch]) + time_offset
        angles = np.concatenate([s.angles for s in batch])
        ranges = np.concatenate([np.asarray(s.ranges, np.float64) for s in batch])
        rmin = np.concatenate([np.full(len(s.ranges), s.range_min) for s in batch])
        rmax = np.concatenate([np.full(len(s.ranges), s.range_max) for s in batch])
        sizes = [len(s.ranges) for s in batch]
        batch.clear()
        with np.errstate(invalid="ignore"):
            ret = np.isfinite(ranges) & (ranges >= rmin) & (ranges < rmax)
            none = (ranges == np.inf) | (np.isfinite(ranges) & (ranges >= rmax))
        use = ret | (none & (no_return_free is not None))
        use &= (times >= trajectory.start) & (times <= trajectory.end)
        if not use.any():
            return
        carve = rmax if no_return_free is None else np.minimum(rmax, no_return_free)
        scan_id = np.repeat(np.arange(len(sizes)), sizes)
        sines.append(sin_incidence(ranges, angles, ret, scan_id)[use])
        length = np.where(ret, ranges, carve)[use]
        hit = ret[use]
        if max_range is not None:
            hit &= length <= max_range
            length = np.minimum(length, max_range)
        T_map_base = trajectory.interpolate_matrices(times[use])
        T = T_map_base @ T_base_profiler
        a = angles[use]
        local = np.column_stack([length * np.cos(a), length * np.sin(a), np.zeros(len(a))])
        end = np.einsum("nij,nj->ni", T[:, :3, :3], local) + T[:, :3, 3]
        starts.append(T[:, :2, 3].copy())
        ends.append(end[:, :2])
        hits.append(hit)

    beams = 0
    for scan in scans:
        batch.append(scan)
        beams += len(scan.ranges)
        if beams >= 200_000:
            flush()
            beams = 0
    flush()
    if not starts:
        return PlanarRays(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, bool), np.zeros(0))
    return PlanarRays(
        np.concatenate(starts), np.concatenate(ends), np.concatenate(hits), np.concatenate(sines)
    )


def sin_incidence(
    ranges: F64, angles: F64, ret: NDArray[np.bool_], scan_id: NDArray[np.int64]
) -> F64:
    """|sin| of the angle between each beam and the surface it hit, in the sensor's plane.

    The surface's direction is the chord between the returns either side of the beam in the
    same scan (``scan_id`` equal), or between the beam and its one neighbouring return; 1 where
    a beam has no neighbouring return (or is not a return itself). A depth edge reads as a
    grazing surface: its beams keep a longer stretch free of misses, which costs free space
    only, never a wall.
    """
    r = np.where(ret, ranges, np.nan)
    x, y = r * np.cos(angles), r * np.sin(angles)

    def neighbour(a: F64, step: int) -> F64:
        out = np.full_like(a, np.nan)
        same = np.zeros(len(a), bool)
        if step > 0:
            out[step:], same[step:] = a[:-step], scan_id[step:] == scan_id[:-step]
        else:
            out[:step], same[:step] = a[-step:], scan_id[:step] == scan_id[-step:]
        return np.where(same & np.isfinite(out), out, np.nan)

    ax, ay = neighbour(x, 1), neighbour(y, 1)
    bx, by = neighbour(x, -1), neighbour(y, -1)
    ax, ay = np.where(np.isfinite(ax), ax, x), np.where(np.isfinite(ay), ay, y)
    bx, by = np.where(np.isfinite(bx), bx, x), np.where(np.isfinite(by), by, y)
    tx, ty = bx - ax, by - ay
    norm = np.hypot(tx, ty)
    with np.errstate(invalid="ignore", divide="ignore"):
        sin = np.abs(np.cos(angles) * ty - np.sin(angles) * tx) / norm
    return np.where(np.isfinite(sin) & (norm > 0), np.minimum(sin, 1.0), 1.0)


def count_hits_misses(
    starts: F64,
    ends: F64,
    hit: NDArray[np.bool_],
    *,
    resolution: float,
    bounds: tuple[float, float, float, float] | None = None,
    margin: float = 0.5,
    miss_margin: F64 | float = 0.0,
    progress: Callable[[int], None] | None = None,
) -> HitMissGrid:
    """Ray-cast (M, 2) segments ``starts → ends`` and count hits (end cells of ``hit`` rays) and
    misses (every other cell passed) per cell of a grid of ``resolution`` m.

    ``bounds`` = (xmin, ymin, xmax, ymax) fixes the grid; by default it covers all segments plus
    ``margin``. Parts of rays outside the grid are ignored. ``miss_margin`` (m, one per ray or
    one for all) is the stretch before a hit where the ray counts no misses (the module doc).
    ``progress`` gets rays done.
    """
    starts = np.asarray(starts, np.float64).reshape(-1, 2)
    ends = np.asarray(ends, np.float64).reshape(-1, 2)
    if bounds is None:
        if len(starts):
            lo = np.minimum(starts.min(axis=0), ends.min(axis=0)) - margin
            hi = np.maximum(starts.max(axis=0), ends.max(axis=0)) + margin
        else:
            lo, hi = np.zeros(2), np.full(2, resolution)
    else:
        lo, hi = np.array(bounds[:2], float), np.array(bounds[2:], float)
    origin = np.floor(lo / resolution) * resolution
    width, height = (np.ceil((hi - origin) / resolution).astype(np.int64) + 1).tolist()
    hits = np.zeros((height, width), np.int64)
    misses = np.zeros((height, width), np.int64)
    sum_x = np.zeros((height, width))
    sum_y = np.zeros((height, width))
    g0 = (starts - origin) / resolution
    g1 = (ends - origin) / resolution
    ends_local = ends - origin
    hit = np.ascontiguousarray(hit, np.bool_)
    length = np.linalg.norm(ends - starts, axis=1)
    short = np.broadcast_to(np.asarray(miss_margin, np.float64), length.shape)
    with np.errstate(invalid="ignore", divide="ignore"):
        keep = np.clip(1.0 - short / length, 0.0, 1.0)
    keep = np.where(np.isfinite(keep), keep, 1.0)
    g1_miss = np.where(hit[:, None], g0 + (g1 - g0) * keep[:, None], g1)
    chunk = 1 << 18  # rays per call: the progress bar moves
    for a in range(0, len(g0), chunk):
        b = min(a + chunk, len(g0))
        _count_rays(
            g0[a:b], g1[a:b], g1_miss[a:b], hit[a:b], ends_local[a:b], hits, misses, sum_x, sum_y
        )
        if progress is not None:
            progress(b)
    return HitMissGrid(
        hits,
        misses,
        float(resolution),
        (float(origin[0]), float(origin[1])),
        np.stack([sum_x, sum_y], axis=-1),
    )


@njit(cache=True, nogil=True)
def _count_rays(
    g0: F64,
    g1: F64,
    g1_miss: F64,
    hit: NDArray[np.bool_],
    ends_local: F64,
    hits: NDArray[np.int64],
    misses: NDArray[np.int64],
    sum_x: F64,
    sum_y: F64,
) -> None:
    """Walk every segment ``g0 → g1`` (cell units) through the grid (`walk_cells_2d`) and count
    a hit (with its end point ``ends_local``, m) in its last cell when ``hit``, and a miss in
    each cell it passes before that: for a hit only up to the cell of ``g1_miss``, a point on
    the same segment (so a prefix of the same walk). Cells outside the grid are skipped."""
    height, width = hits.shape
    cells = np.empty((cells_bound_2d(g0, g1), 2), np.int64)
    for k in range(len(g0)):
        n = walk_cells_2d(g0[k, 0], g0[k, 1], g1[k, 0], g1[k, 1], cells)
        if n == 0:
            continue
        stop = n - 1 if hit[k] else n
        if hit[k] and (g1_miss[k, 0] != g1[k, 0] or g1_miss[k, 1] != g1[k, 1]):
            sx, sy = np.floor(g1_miss[k, 0]), np.floor(g1_miss[k, 1])
            for j in range(n - 1, -1, -1):
                if cells[j, 0] == sx and cells[j, 1] == sy:
                    stop = min(j + 1, n - 1)
                    break
        for j in range(stop):
            ix, iy = cells[j, 0], cells[j, 1]
            if 0 <= ix < width and 0 <= iy < height:
                misses[iy, ix] += 1
        ix, iy = cells[n - 1, 0], cells[n - 1, 1]
        if hit[k] and 0 <= ix < width and 0 <= iy < height:
            hits[iy, ix] += 1
            sum_x[iy, ix] += ends_local[k, 0]
            sum_y[iy, ix] += ends_local[k, 1]


def occupancy_states(
    counts: HitMissGrid,
    *,
    occupied_threshold: float = 0.4,
    min_observations: int = 1,
    sharpen: bool = True,
) -> NDArray[np.int8]:
    """(H, W) int8: −1 unknown (fewer than ``min_observations``), 100 where
    ``p > occupied_threshold`` and there is at least one hit, else 0 (free).

    Range noise spreads the hits of a surface over the cell holding it and its neighbours (at
    5 cm cells and 1 cm noise, a wall near a cell boundary occupies two cells). With ``sharpen``
    (needs ``counts.hit_sum``), an occupied cell is kept only when the centroid of the hits in
    its 3×3 neighbourhood — the local surface, its noise averaged over all those hits — lies in
    the cell; the others (the noise fringe) become unknown.
    """
    total = counts.hits + counts.misses
    p = counts.probability
    data = np.full(total.shape, UNKNOWN, np.int8)
    seen = total >= max(min_observations, 1)
    data[seen] = FREE
    with np.errstate(invalid="ignore"):
        occupied = seen & (counts.hits > 0) & (p > occupied_threshold)
    data[occupied] = OCCUPIED
    if sharpen and counts.hit_sum is not None:
        from scipy.ndimage import uniform_filter

        def box(a: F64) -> F64:
            return np.asarray(uniform_filter(a, size=3, mode="constant"), np.float64) * 9.0

        n = box(counts.hits.astype(np.float64))
        rows, cols = np.nonzero(occupied)
        cx = box(counts.hit_sum[..., 0])[rows, cols] / n[rows, cols] / counts.resolution
        cy = box(counts.hit_sum[..., 1])[rows, cols] / n[rows, cols] / counts.resolution
        fringe = (np.floor(cx) != cols) | (np.floor(cy) != rows)
        data[rows[fringe], cols[fringe]] = UNKNOWN
    return data


def profiler_occupancy(
    scans: Sequence[LaserScan],
    trajectory: Trajectory,
    T_base_profiler: F64,
    *,
    resolution: float = 0.05,
    occupied_threshold: float = 0.4,
    min_observations: int = 1,
    sharpen: bool = True,
    no_return_free: float | None = None,
    max_range: float | None = None,
    surface_margin: float | None = None,
    bounds: tuple[float, float, float, float] | None = None,
    progress: Callable[[int], None] | None = None,
) -> tuple[NDArray[np.int8], HitMissGrid]:
    """Occupancy grid of the profiler along ``trajectory`` (``T_map_base``): states and counts.

    The states use ``p = hits/(hits+misses) > occupied_threshold`` (see `occupancy_states`);
    wrap them as ``OccupancyGrid(states, counts.resolution, (*counts.origin, 0.0))``. A return's
    misses stop ``surface_margin`` (m, perpendicular; None: one cell, 0: off) short of the
    surface it hit (the module doc).
    """
    rays = profiler_rays(
        scans, trajectory, T_base_profiler, no_return_free=no_return_free, max_range=max_range
    )
    margin = resolution if surface_margin is None else float(surface_margin)
    miss_margin = np.minimum(margin / np.maximum(rays.sin_incidence, 1e-6), MAX_MISS_MARGIN)
    counts = count_hits_misses(
        rays.starts,
        rays.ends,
        rays.hit,
        resolution=resolution,
        miss_margin=miss_margin,
        bounds=bounds,
        progress=progress,
    )
    states = occupancy_states(
        counts,
        occupied_threshold=occupied_threshold,
        min_observations=min_observations,
        sharpen=sharpen,
    )
    return states, counts
