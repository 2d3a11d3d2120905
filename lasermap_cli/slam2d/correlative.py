"""Correlative scan-to-map matching by branch and bound (Olson 2009; Hess et al. 2016, §V).

The scan is matched against a likelihood grid of the target submap (`ScoreMap`: 1 on the
surface, falling to 0 at the TSD truncation radius, 0 where the map has seen nothing) by an
exhaustive search over a window of translations and rotations — made fast by branch and bound
over a pyramid of max-pooled grids: level ``h`` holds, per cell, the largest score of the
2ʰ × 2ʰ cells above and to the right of it, so the score of the scan at a level-``h`` node is
an upper bound of every translation the node covers. Nodes are expanded depth first, best
child first, and pruned when their bound cannot beat the best full-resolution score found.

The search does not rely on the prediction being close: it only needs the true pose inside
the window. Ties along a direction the scan cannot observe (a corridor's axis) go to the
candidate nearest the prediction (a small quadratic penalty, bounded per node).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_edt

from lasermap_cli.slam2d.tsd_grid import TsdGrid

__all__ = ["CorrelativeMatch", "FreeRays", "ScoreMap", "correlative_search"]

F64 = NDArray[np.float64]
F32 = NDArray[np.float32]


@njit(cache=True, nogil=True)
def _max_pool(prev: F32, step: int, out: F32) -> None:
    """``out[i, j] = max(prev[i, j], prev[i + step, j], prev[i, j + step], prev[i + step,
    j + step])`` (0 beyond the grid): one pyramid level from the one below."""
    rows, cols = prev.shape
    for i in range(rows):
        for j in range(cols):
            m = prev[i, j]
            if i + step < rows:
                m = max(m, prev[i + step, j])
                if j + step < cols:
                    m = max(m, prev[i + step, j + step])
            if j + step < cols:
                m = max(m, prev[i, j + step])
            out[i, j] = m


@njit(cache=True, nogil=True)
def _carve_free(
    score: F32,
    inv_cell: float,
    gx0: int,
    gy0: int,
    origin_x: float,
    origin_y: float,
    heading: F64,
    ranges: F64,
    margin: float,
    value: float,
) -> None:
    """Set the cells that the rays (``heading`` rad in the map frame, ``ranges`` m) pass
    through, up to ``margin`` before their return, to ``value`` where they score 0."""
    rows, cols = score.shape
    step = 0.5 / inv_cell
    for b in range(len(ranges)):
        r = ranges[b] - margin
        if not r > 0:
            continue
        c, s = math.cos(heading[b]), math.sin(heading[b])
        t = 0.0
        while t < r:
            j = math.floor((origin_x + c * t) * inv_cell) - gx0
            i = math.floor((origin_y + s * t) * inv_cell) - gy0
            if 0 <= i < rows and 0 <= j < cols and score[i, j] <= 0.0:
                score[i, j] = value
            t += step


@dataclass(frozen=True)
class FreeRays:
    """A scan's rays through free space: sensor pose (map frame), beam headings, ranges."""

    pose: F64
    angles: F64  # sensor frame, rad
    ranges: F64  # m, only returns (no-returns carve nothing)


class ScoreMap:
    """A likelihood grid (of a TSD grid, `of_grid`; of a point cloud, `of_points`) and its
    max-pooled pyramid (built on demand).

    With ``free`` (the recent scans' rays), the cells those rays crossed (seen empty) score
    ``free_score`` (< 0): a scan placed so that its returns lie in space seen empty is worse
    than one whose extra returns fall where nothing was seen (a corridor's unmapped end).
    """

    def __init__(self, score: F32, cell_size: float, gx0: int, gy0: int) -> None:
        """``score`` (rows y, columns x) whose cell (0, 0) is the global cell (``gx0``, ``gy0``)
        of size ``cell_size``; `of_grid` and `of_points` build one."""
        self.cell_size = cell_size
        self.gx0, self.gy0 = gx0, gy0
        self.levels: list[F32] = [np.ascontiguousarray(score, np.float32)]

    @classmethod
    def of_grid(
        cls,
        grid: TsdGrid,
        min_weight: float = 0.0,
        *,
        free: list[FreeRays] | None = None,
        free_score: float = -1.0,
    ) -> ScoreMap:
        """The likelihood of a TSD grid: 1 on the surface, 0 at the truncation radius and
        where nothing (or no more than ``min_weight``) was seen; ``free`` rays carve
        ``free_score``."""
        sdf = np.nan_to_num(grid.sdf, nan=grid.truncation)
        score = np.clip(1.0 - np.abs(sdf) / grid.truncation, 0.0, 1.0).astype(np.float32)
        score[grid.weight <= min_weight] = 0.0
        for rays in free or []:
            _carve_free(
                score,
                1.0 / grid.cell_size,
                grid.gx0,
                grid.gy0,
                float(rays.pose[0]),
                float(rays.pose[1]),
                np.ascontiguousarray(rays.pose[2] + rays.angles, np.float64),
                np.ascontiguousarray(rays.ranges, np.float64),
                2.0 * grid.truncation,
                free_score,
            )
        return cls(score, grid.cell_size, grid.gx0, grid.gy0)

    @classmethod
    def of_points(cls, points: F64, cell_size: float, truncation: float) -> ScoreMap:
        """The likelihood of a point cloud (a finished submap's, whose grid is gone): 1 at a
        point's cell, falling to 0 at ``truncation`` from the nearest point (the TSD's surface
        band), 0 beyond and outside the points' extent plus that margin."""
        margin = math.ceil(truncation / cell_size) + 1
        cells = np.floor(np.asarray(points, np.float64) / cell_size).astype(np.int64)
        lo = cells.min(axis=0) - margin
        hi = cells.max(axis=0) + margin
        empty = np.ones((int(hi[1] - lo[1]) + 1, int(hi[0] - lo[0]) + 1), bool)
        empty[cells[:, 1] - lo[1], cells[:, 0] - lo[0]] = False
        d = distance_transform_edt(empty) * cell_size
        score = np.clip(1.0 - d / truncation, 0.0, 1.0).astype(np.float32)
        return cls(score, cell_size, int(lo[0]), int(lo[1]))

    def level(self, h: int) -> F32:
        """Pyramid level ``h`` (0: the likelihood grid itself)."""
        while len(self.levels) <= h:
            prev = self.levels[-1]
            out = np.empty_like(prev)
            _max_pool(prev, 1 << (len(self.levels) - 1), out)
            self.levels.append(out)
        return self.levels[h]

    def stack(self, depth: int) -> F32:
        """Levels 0…``depth`` as one (depth + 1, rows, cols) array (for the kernel)."""
        return np.ascontiguousarray(np.stack([self.level(h) for h in range(depth + 1)]))


@dataclass(frozen=True)
class CorrelativeMatch:
    """The best pose of the search, its mean score (0…1) and the search's size."""

    pose: F64
    score: float
    step: float  # the rotation step, rad
    rotations: int
    nodes: int  # pyramid nodes scored (the branch and bound's work)


@njit(cache=True, nogil=True)
def _node_score(
    levels: F32, h: int, cx: NDArray[np.int64], cy: NDArray[np.int64], r: int, x: int, y: int
) -> float:
    rows, cols = levels.shape[1], levels.shape[2]
    s = 0.0
    n = cx.shape[1]
    for k in range(n):
        i = cy[r, k] + y
        j = cx[r, k] + x
        if 0 <= i < rows and 0 <= j < cols:
            s += levels[h, i, j]
    return s / n


@njit(cache=True, nogil=True)
def _penalty_bound(x: int, y: int, size: int, yaw2: float, w_xy: float, w_yaw: float) -> float:
    """The smallest penalty over the node's cells [x, x + size) × [y, y + size)."""
    dx = 0 if x <= 0 <= x + size - 1 else min(abs(x), abs(x + size - 1))
    dy = 0 if y <= 0 <= y + size - 1 else min(abs(y), abs(y + size - 1))
    return w_xy * (dx * dx + dy * dy) + w_yaw * yaw2


@njit(cache=True, nogil=True)
def _branch_and_bound(
    levels: F32,
    cx: NDArray[np.int64],
    cy: NDArray[np.int64],
    yaws: F64,
    wx: int,
    depth: int,
    w_xy: float,
    w_yaw: float,
    min_score: float,
) -> tuple[int, int, int, float, int]:
    """Best (rotation, x, y) in cells within ±``wx`` and its penalised score."""
    n_rot = cx.shape[0]
    top = 1 << depth
    per_side = (2 * wx) // top + 1
    cap = n_rot * per_side * per_side + 8 * (depth + 1) + 8
    st_r = np.empty(cap, np.int64)
    st_x = np.empty(cap, np.int64)
    st_y = np.empty(cap, np.int64)
    st_h = np.empty(cap, np.int64)
    st_s = np.empty(cap, np.float64)
    # the top level, sorted ascending so that the best is popped first
    m = 0
    for r in range(n_rot):
        for a in range(per_side):
            for b in range(per_side):
                x = -wx + a * top
                y = -wx + b * top
                st_r[m], st_x[m], st_y[m], st_h[m] = r, x, y, depth
                st_s[m] = _node_score(levels, depth, cx, cy, r, x, y) - _penalty_bound(
                    x, y, top, yaws[r] ** 2, w_xy, w_yaw
                )
                m += 1
    order = np.argsort(st_s[:m])
    st_r[:m] = st_r[:m][order]
    st_x[:m] = st_x[:m][order]
    st_y[:m] = st_y[:m][order]
    st_h[:m] = st_h[:m][order]
    st_s[:m] = st_s[:m][order]
    nodes = m
    best_r, best_x, best_y, best_s = -1, 0, 0, min_score
    ch_x = np.empty(4, np.int64)
    ch_y = np.empty(4, np.int64)
    ch_s = np.empty(4, np.float64)
    while m > 0:
        m -= 1
        r, x, y, h, s = st_r[m], st_x[m], st_y[m], st_h[m], st_s[m]
        if s <= best_s:
            continue
        if h == 0:
            best_r, best_x, best_y, best_s = r, x, y, s
            continue
        half = 1 << (h - 1)
        c = 0
        for ox in (0, half):
            for oy in (0, half):
                if x + ox > wx or y + oy > wx:
                    continue
                ch_x[c], ch_y[c] = x + ox, y + oy
                ch_s[c] = _node_score(levels, h - 1, cx, cy, r, x + ox, y + oy) - _penalty_bound(
                    x + ox, y + oy, half, yaws[r] ** 2, w_xy, w_yaw
                )
                c += 1
        nodes += c
        # push the children worst first (the best is popped next)
        for _ in range(c):
            worst = -1
            for q in range(c):
                if ch_s[q] > -math.inf and (worst < 0 or ch_s[q] < ch_s[worst]):
                    worst = q
            if ch_s[worst] > best_s:
                st_r[m], st_x[m], st_y[m], st_h[m], st_s[m] = (
                    r,
                    ch_x[worst],
                    ch_y[worst],
                    h - 1,
                    ch_s[worst],
                )
                m += 1
            ch_s[worst] = -math.inf
    return best_r, best_x, best_y, best_s, nodes


def correlative_search(
    scores: ScoreMap,
    points: F64,
    centre: F64,
    *,
    window_xy: float,
    window_yaw: float,
    max_points: int = 200,
    penalty_xy: float = 1.0,
    penalty_yaw: float = 1.0,
) -> CorrelativeMatch | None:
    """The pose (x, y, yaw) within ±``window_xy`` (m) and ±``window_yaw`` (rad) of ``centre``
    that best places ``points`` ((N, 2), sensor frame) on ``scores``: the mean likelihood less
    ``0.01·((d/penalty_xy)² + (Δyaw/penalty_yaw)²)`` (d in m, Δyaw in rad; breaks ties towards
    ``centre``). The rotation step moves the 90th-percentile range by one cell. None when
    there are no points.
    """
    pts = np.asarray(points, np.float64)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        return None
    if len(pts) > max_points:
        pts = pts[np.linspace(0, len(pts) - 1, max_points).astype(np.int64)]
    c = scores.cell_size
    reach = max(float(np.quantile(np.hypot(pts[:, 0], pts[:, 1]), 0.9)), 4 * c)
    step = math.acos(max(-1.0, 1.0 - c * c / (2.0 * reach * reach)))
    n_half = max(0, math.ceil(window_yaw / step))
    yaws = np.arange(-n_half, n_half + 1, dtype=np.float64) * step
    wx = max(1, math.ceil(window_xy / c))
    depth = max(0, min(7, math.ceil(math.log2(max(2 * wx + 1, 1))) - 2))
    levels = scores.stack(depth)
    # the cells of the score grid under the points of each rotation (translation 0)
    a = float(centre[2]) + yaws
    cos_a, sin_a = np.cos(a)[:, None], np.sin(a)[:, None]
    wx_m = centre[0] + cos_a * pts[:, 0] - sin_a * pts[:, 1]
    wy_m = centre[1] + sin_a * pts[:, 0] + cos_a * pts[:, 1]
    cx = np.floor(wx_m / c).astype(np.int64) - scores.gx0
    cy = np.floor(wy_m / c).astype(np.int64) - scores.gy0
    w_xy = 0.01 * (c / penalty_xy) ** 2
    w_yaw = 0.01 / penalty_yaw**2
    r, x, y, s, nodes = _branch_and_bound(
        levels,
        np.ascontiguousarray(cx),
        np.ascontiguousarray(cy),
        yaws,
        wx,
        depth,
        w_xy,
        w_yaw,
        -1e9,
    )
    if r < 0:
        return None
    pose = np.array([centre[0] + x * c, centre[1] + y * c, centre[2] + yaws[r]])
    return CorrelativeMatch(
        pose=pose, score=float(s), step=step, rotations=len(yaws), nodes=int(nodes)
    )
