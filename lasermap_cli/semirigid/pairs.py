"""Closest-point pairs between points recorded far apart in time, and local surface normals.

Pairs are only formed between points at least ``min_separation`` seconds apart (Elseberg et
al. 2013: points of the same sweep carry no information about the trajectory error). The search
is exact: every point within the match distance is looked at (a hash grid of cells as wide as
that distance), and the nearest one far enough in time is the partner.
"""

from __future__ import annotations

import threading

import numba
import numpy as np
from numba import njit, prange
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from lasermap_cli.geometry.bounds import column_min
from lasermap_cli.geometry.eigen3 import symmetric3_eigen
from lasermap_cli.geometry.hashgrid import cell_keys

__all__ = ["closest_pairs", "estimate_normals", "neighbourhoods", "time_blocks"]

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


def _tree(points: F64) -> cKDTree:
    """A k-d tree split at the midpoint, not the median, and without shrinking each node to its
    points' bounding box: built ≈3× faster, and the queries here are no slower (the answers are
    the same exact nearest neighbours)."""
    return cKDTree(points, balanced_tree=False, compact_nodes=False)


def time_blocks(times: F64, length: float) -> I64:
    """Block number of each time, blocks of ``length`` seconds from the earliest time."""
    if len(times) == 0:
        return np.zeros(0, np.int64)
    return np.floor((times - times.min()) / max(length, 1e-9)).astype(np.int64)


# the cell columns (dx, dy) around a point, its own first and the nearest faces next, so that
# the nearest partner found so far bounds the rest (a cell farther away cannot hold a nearer one)
_COLUMNS = np.array([(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)])


@njit(cache=True, inline="always")
def _scan_cell(
    target: int,
    q: int,
    sorted_keys: I64,
    order: I64,
    points: F64,
    times: F64,
    i: int,
    sep: float,
    b: float,
    j_best: int,
) -> tuple[float, int, int]:
    """Walk the points of cell ``target`` from sorted position ``q``: the nearest far-in-time
    one, ``(b, j_best)`` updated, and the position after the cell."""
    px, py, pz, pt = points[i, 0], points[i, 1], points[i, 2], times[i]
    n = len(sorted_keys)
    while q < n and sorted_keys[q] == target:
        j = order[q]
        q += 1
        if abs(times[j] - pt) < sep:
            continue
        ex, ey, ez = points[j, 0] - px, points[j, 1] - py, points[j, 2] - pz
        d2 = ex * ex + ey * ey + ez * ez
        if d2 < b or (d2 == b and j_best >= 0 and j < j_best):
            b, j_best = d2, j
    return b, j_best, q


@njit(cache=True, parallel=True)
def _nearest_far(
    points: F64,
    times: F64,
    sorted_keys: I64,
    order: I64,
    span: I64,
    lo: F64,
    cell: float,
    r2: float,
    sep: float,
) -> tuple[I64, F64]:
    """For each point (in cell order) the nearest point within ``√r2`` at least ``sep`` apart
    in time, scanning the 27 cells around it (nine z-columns of three consecutive keys), its
    own cell first; a cell is skipped when the gap from the point to it exceeds the nearest
    distance so far (exact: nothing nearer, or as near, is skipped; ties go to the lowest
    index)."""
    n = len(points)
    partner = np.full(n, -1, np.int64)
    best = np.full(n, np.inf)
    ny, nz = span[0], span[1]
    guard = 1e-9  # m: rounding between a point's key and its offset in the cell
    for s in prange(n):
        i = order[s]
        key = sorted_keys[s]
        ux = (points[i, 0] - lo[0]) / cell
        uy = (points[i, 1] - lo[1]) / cell
        uz = (points[i, 2] - lo[2]) / cell
        fx, fy, fz = ux - np.floor(ux), uy - np.floor(uy), uz - np.floor(uz)
        down = max(fz * cell - guard, 0.0) ** 2  # squared gap to the cell below, and above
        up = max((1.0 - fz) * cell - guard, 0.0) ** 2
        b, j_best = r2, -1
        for c in range(9):
            dx, dy = _COLUMNS[c, 0], _COLUMNS[c, 1]
            gx = 0.0 if dx == 0 else (fx if dx < 0 else 1.0 - fx) * cell - guard
            gy = 0.0 if dy == 0 else (fy if dy < 0 else 1.0 - fy) * cell - guard
            gap = max(gx, 0.0) ** 2 + max(gy, 0.0) ** 2
            if gap > b:
                continue
            middle = key + (dx * ny + dy) * nz
            q = np.searchsorted(sorted_keys, middle)
            b, j_best, q = _scan_cell(
                middle, q, sorted_keys, order, points, times, i, sep, b, j_best
            )
            if gap + up <= b:
                b, j_best, _ = _scan_cell(
                    middle + 1, q, sorted_keys, order, points, times, i, sep, b, j_best
                )
            if gap + down <= b:
                q = np.searchsorted(sorted_keys, middle - 1)
                b, j_best, _ = _scan_cell(
                    middle - 1, q, sorted_keys, order, points, times, i, sep, b, j_best
                )
        if j_best >= 0:
            partner[i] = j_best
            best[i] = np.sqrt(b)
    return partner, best


def closest_pairs(
    points: F64,
    times: F64,
    *,
    max_distance: float,
    min_separation: float,
    workers: int = -1,
) -> tuple[I64, I64, F64]:
    """For each point its closest partner within ``max_distance`` recorded at least
    ``min_separation`` s apart: ``(index_a, index_b, distance)`` (points without one left out).

    A hash grid of cells ``max_distance`` wide, every point's 27 cells scanned in compiled
    code, points in parallel (``workers`` threads, −1: all cores). It replaced k-d tree queries
    of growing neighbour lists (≈5× the CPU time: a point's own densely sampled sweep crowds the
    list, so thousands of points needed lists of hundreds to reach a partner)."""
    n = len(points)
    if n < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    points = np.ascontiguousarray(points, np.float64)
    cell = max(float(max_distance), 1e-9)
    lo = column_min(points)
    keys, span = cell_keys(points, cell, lo)
    order = np.argsort(keys, kind="stable")
    previous = numba.get_num_threads()
    if workers > 0:
        numba.set_num_threads(min(workers, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    try:
        partner, best = _nearest_far(
            points,
            np.ascontiguousarray(times, np.float64),
            keys[order],
            order,
            span,
            lo,
            cell,
            float(max_distance) ** 2,
            float(min_separation),
        )
    finally:
        numba.set_num_threads(previous)
    ok = np.flatnonzero(partner >= 0)
    return ok.astype(np.int64), partner[ok], best[ok]


def neighbourhoods(points: F64, groups: I64, *, neighbours: int = 10, workers: int = -1) -> I64:
    """Indices (n, k) of each point's ``k`` nearest points of the same group (e.g. the same
    time block, so that misaligned passes don't mix); groups smaller than ``k`` repeat their
    farthest member. Computed once: inside a block the refinement moves points almost rigidly."""
    index = np.zeros((len(points), max(neighbours, 1)), np.int64)
    order = np.argsort(groups, kind="stable")
    cuts = np.flatnonzero(np.diff(groups[order])) + 1
    for members in np.split(order, cuts):
        k = min(neighbours, len(members))
        _, idx = _tree(points[members]).query(points[members], k=k, workers=workers)
        idx = np.asarray(idx, np.int64).reshape(len(members), k)
        index[members] = members[np.pad(idx, ((0, 0), (0, neighbours - k)), mode="edge")]
    return index


def _covariances_py(points: F64, neighbourhood: I64) -> tuple[F64, F64, F64, F64, F64, F64]:
    """The six entries (xx, yy, zz, xy, xz, yz) of each neighbourhood's covariance (sums of
    squared deviations from its mean), about the first neighbour so the sums stay small."""
    n, k = neighbourhood.shape
    out = np.zeros((6, n))
    for i in prange(n):
        first = neighbourhood[i, 0]
        ox, oy, oz = points[first, 0], points[first, 1], points[first, 2]
        sx = sy = sz = sxx = syy = szz = sxy = sxz = syz = 0.0
        for m in range(k):
            j = neighbourhood[i, m]
            x, y, z = points[j, 0] - ox, points[j, 1] - oy, points[j, 2] - oz
            sx += x
            sy += y
            sz += z
            sxx += x * x
            syy += y * y
            szz += z * z
            sxy += x * y
            sxz += x * z
            syz += y * z
        out[0, i] = sxx - sx * sx / k
        out[1, i] = syy - sy * sy / k
        out[2, i] = szz - sz * sz / k
        out[3, i] = sxy - sx * sy / k
        out[4, i] = sxz - sx * sz / k
        out[5, i] = syz - sy * sz / k
    return out[0], out[1], out[2], out[3], out[4], out[5]


# points in parallel from the main thread; one thread each inside the coarse step's thread
# pool (numba's workqueue layer, used where OpenMP and TBB are missing, must not be entered
# from several threads at once). The serial one is not cached: numba's cache is keyed by the
# Python function, so two cached builds of it would share one entry.
_covariances = njit(cache=True, parallel=True)(_covariances_py)
_covariances_serial = njit(_covariances_py)


def estimate_normals(points: F64, neighbourhood: I64) -> tuple[F64, F64]:
    """Unit normals and planarity ``(λ₂ − λ₃)/λ₁`` (eigenvalues λ₁ ≥ λ₂ ≥ λ₃ of the
    neighbourhood's covariance; 1 = a flat patch, 0 = a line or a blob — a line of points, such
    as one scan line, would give any normal about itself) from the points ``neighbourhood``
    (n, k) indexes. The covariances compiled, points in parallel (`_covariances`: the array
    version gathered a (3, n, k) copy per call, 1.3 s of each paper-survey iteration), their
    eigen-decomposition in closed form (`symmetric3_eigen`)."""
    kernel = (
        _covariances
        if threading.current_thread() is threading.main_thread()
        else _covariances_serial
    )
    values, normals = symmetric3_eigen(
        *kernel(np.ascontiguousarray(points, np.float64), np.ascontiguousarray(neighbourhood))
    )
    planarity = (values[:, 1] - values[:, 0]) / np.maximum(values[:, 2], 1e-30)
    return normals, planarity
