"""Exact traversal of grid cells by many line segments at once, in 2D or 3D.

Amanatides & Woo (1987), "A fast voxel traversal algorithm for ray tracing", visit the cells a
segment crosses in the order of the parameters ``t`` at which it crosses the grid lines
``x = k`` (``tMaxX`` / ``tDeltaX``) and ``y = k`` (and ``z = k``). Here the same sequence is
built for all segments together without a loop per cell: every crossing parameter of every
segment is enumerated (one arithmetic progression per axis), the crossings are sorted per
segment, and the cell between two consecutive crossings is the cell of their midpoint. The
result is exactly the set of cells the segment passes through (cell units: the grid line
``k`` lies at coordinate ``k``; cell ``i`` spans ``[i, i+1)``), except for measure-zero
cases: a corner touched within ~1e-10 of a cell is skipped, and a segment that starts exactly
on a grid line and moves towards lower coordinates starts in the lower cell.

Cost is linear in the number of visited cells (≈ 9 M cells/s on one core). The maps count or
mark cells, so they walk the segments one by one instead, compiled (`walk_cells_2d`,
`walk_cells_3d`: the same cells, about 150 M cells/s in 2D, no cell list in memory);
`segment_cells` is the exact reference the tests hold those walks to.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = [
    "cells_bound_2d",
    "cells_bound_3d",
    "segment_cells",
    "walk_cells_2d",
    "walk_cells_3d",
]

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


_MAX_SEGMENTS = 1 << 20  # segments per sort: keeps ``segment + t/2`` exact to ~1e-9 in t


def segment_cells(starts: F64, ends: F64) -> tuple[I64, I64, NDArray[np.bool_]]:
    """Cells crossed by the segments ``starts[i] → ends[i]`` ((M, D) in cell units, D = 2 or 3).

    Returns ``(segment, cells, last)``: for every visited cell the segment index, the (K, D)
    integer cell and whether it is the segment's final cell (the one holding ``ends[i]``).
    Cells come in traversal order per segment, segments in index order.
    """
    g0 = np.asarray(starts, np.float64)
    g1 = np.asarray(ends, np.float64)
    m, dims = g0.shape
    if m > _MAX_SEGMENTS:
        parts = [
            segment_cells(g0[a : a + _MAX_SEGMENTS], g1[a : a + _MAX_SEGMENTS])
            for a in range(0, m, _MAX_SEGMENTS)
        ]
        offsets = np.arange(0, m, _MAX_SEGMENTS)
        return (
            np.concatenate([p[0] + o for p, o in zip(parts, offsets, strict=True)]),
            np.concatenate([p[1] for p in parts]),
            np.concatenate([p[2] for p in parts]),
        )
    if m == 0:
        return np.zeros(0, np.int64), np.zeros((0, dims), np.int64), np.zeros(0, bool)
    delta = g1 - g0
    with np.errstate(divide="ignore"):
        inv = 1.0 / delta
    # one sort key per crossing: segment + t/2 with t in [0, 1] (t = 0 start, t = 1 end)
    index = np.arange(m, dtype=np.float64)
    keys = [index, index + 0.5]
    for axis in range(dims):
        a0 = g0[:, axis]
        lo = np.minimum(a0, g1[:, axis])
        hi = np.maximum(a0, g1[:, axis])
        first = np.floor(lo) + 1.0  # grid lines strictly inside (lo, hi)
        count = np.maximum(np.ceil(hi) - first, 0).astype(np.int64)
        total = int(count.sum())
        if total == 0:
            continue
        has = count > 0
        half_inv = np.where(has, 0.5 * inv[:, axis], 0.0)
        base = np.where(has, index + (first - a0) * half_inv, 0.0)
        start = (np.cumsum(count) - count).astype(np.float64)
        step = np.arange(total, dtype=np.float64) - np.repeat(start, count)
        keys.append(np.repeat(base, count) + step * np.repeat(half_inv, count))
    key = np.sort(np.concatenate(keys))
    seg_all = key.astype(np.int64)
    t_all = 2.0 * (key - seg_all)
    change = np.empty(len(key), bool)
    change[0] = True
    change[1:] = seg_all[1:] != seg_all[:-1]
    t_all[change] = 0.0  # guard: a start that rounded into its neighbour
    nxt = np.empty_like(t_all)
    nxt[:-1] = t_all[1:]
    nxt[-1] = 2.0
    same = np.empty(len(key), bool)
    same[:-1] = ~change[1:]
    same[-1] = False
    i = np.flatnonzero(same & (nxt - t_all > 1e-12))
    seg = seg_all[i]
    mid = 0.5 * (t_all[i] + nxt[i])
    cells = np.empty((len(i), dims), np.int64)
    for axis in range(dims):
        cells[:, axis] = np.floor(g0[:, axis][seg] + delta[:, axis][seg] * mid)
    last = nxt[i] >= 1.0
    # an end exactly on a grid line lies in the next cell (cells are half-open)
    end_cells = np.floor(g1[seg[last]]).astype(np.int64)
    moved = np.any(end_cells != cells[last], axis=1)
    if moved.any():
        where = np.flatnonzero(last)[moved]
        last[where] = False
        seg = np.concatenate([seg, seg[where]])
        cells = np.concatenate([cells, end_cells[moved]])
        last = np.concatenate([last, np.ones(len(where), bool)])
        order = np.argsort(seg, kind="stable")
        seg, cells, last = seg[order], cells[order], last[order]
    return seg, cells, last


@njit(cache=True, nogil=True)
def walk_cells_2d(x0: float, y0: float, x1: float, y1: float, cells: I64) -> int:
    """The cells (cell units) the segment (x0, y0) → (x1, y1) passes, in order, into the first
    rows of ``cells`` ((K, 2) columns x, y; K ≥ |Δ⌊x⌋| + |Δ⌊y⌋| + 1); returns how many. The
    last is the cell holding the end. Amanatides & Woo: the next cell is across whichever grid
    line the segment meets first. A non-finite segment has no cells."""
    if not (math.isfinite(x0) and math.isfinite(y0) and math.isfinite(x1) and math.isfinite(y1)):
        return 0
    ix, iy = math.floor(x0), math.floor(y0)
    ex, ey = math.floor(x1), math.floor(y1)
    dx, dy = x1 - x0, y1 - y0
    step_x = 1 if dx > 0 else -1
    step_y = 1 if dy > 0 else -1
    # ray parameter of the next vertical / horizontal grid line, and between two of them
    t_x = ((ix + 1 - x0) / dx if dx > 0 else (x0 - ix) / -dx) if dx != 0 else math.inf
    t_y = ((iy + 1 - y0) / dy if dy > 0 else (y0 - iy) / -dy) if dy != 0 else math.inf
    dt_x = abs(1.0 / dx) if dx != 0 else math.inf
    dt_y = abs(1.0 / dy) if dy != 0 else math.inf
    k = 0
    while True:
        cells[k, 0], cells[k, 1] = ix, iy
        k += 1
        if ix == ex and iy == ey:
            return k
        # an axis already at its last cell does not step again (rounding near a corner)
        if iy == ey or (ix != ex and t_x < t_y):
            ix += step_x
            t_x += dt_x
        else:
            iy += step_y
            t_y += dt_y


@njit(cache=True, nogil=True)
def cells_bound_2d(g0: F64, g1: F64) -> int:
    """The most cells any of the segments ``g0 → g1`` ((M, 2), cell units) passes: the size of
    the `walk_cells_2d` buffer."""
    most = 1
    for k in range(len(g0)):
        x0, y0, x1, y1 = g0[k, 0], g0[k, 1], g1[k, 0], g1[k, 1]
        if math.isfinite(x0) and math.isfinite(y0) and math.isfinite(x1) and math.isfinite(y1):
            n = abs(math.floor(x1) - math.floor(x0)) + abs(math.floor(y1) - math.floor(y0)) + 1
            most = max(most, n)
    return most


@njit(cache=True, nogil=True)
def walk_cells_3d(
    x0: float, y0: float, z0: float, x1: float, y1: float, z1: float, cells: I64
) -> int:
    """`walk_cells_2d` in 3D: the voxels (voxel units) the segment passes, in order, into the
    first rows of ``cells`` ((K, 3); K ≥ |Δ⌊x⌋| + |Δ⌊y⌋| + |Δ⌊z⌋| + 1); returns how many, the
    last holding the end. A non-finite segment has none."""
    if not (math.isfinite(x0 + y0 + z0) and math.isfinite(x1 + y1 + z1)):
        return 0
    ix, iy, iz = math.floor(x0), math.floor(y0), math.floor(z0)
    ex, ey, ez = math.floor(x1), math.floor(y1), math.floor(z1)
    dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
    sx = 1 if dx > 0 else -1
    sy = 1 if dy > 0 else -1
    sz = 1 if dz > 0 else -1
    tx = ((ix + 1 - x0) / dx if dx > 0 else (x0 - ix) / -dx) if dx != 0 else math.inf
    ty = ((iy + 1 - y0) / dy if dy > 0 else (y0 - iy) / -dy) if dy != 0 else math.inf
    tz = ((iz + 1 - z0) / dz if dz > 0 else (z0 - iz) / -dz) if dz != 0 else math.inf
    ddx = abs(1.0 / dx) if dx != 0 else math.inf
    ddy = abs(1.0 / dy) if dy != 0 else math.inf
    ddz = abs(1.0 / dz) if dz != 0 else math.inf
    k = 0
    while True:
        cells[k, 0], cells[k, 1], cells[k, 2] = ix, iy, iz
        k += 1
        if ix == ex and iy == ey and iz == ez:
            return k
        # the next voxel lies across the nearest grid plane; an axis at its end stays
        if ix != ex and (tx <= ty or iy == ey) and (tx <= tz or iz == ez):
            ix += sx
            tx += ddx
        elif iy != ey and (ty <= tz or iz == ez):
            iy += sy
            ty += ddy
        else:
            iz += sz
            tz += ddz


@njit(cache=True, nogil=True)
def cells_bound_3d(g0: F64, g1: F64) -> int:
    """The most voxels any of the segments ``g0 → g1`` ((M, 3), voxel units) passes: the size
    of the `walk_cells_3d` buffer."""
    most = 1
    for k in range(len(g0)):
        a, b = g0[k], g1[k]
        if math.isfinite(a[0] + a[1] + a[2]) and math.isfinite(b[0] + b[1] + b[2]):
            n = 1
            for axis in range(3):
                n += abs(math.floor(b[axis]) - math.floor(a[axis]))
            most = max(most, n)
    return most
