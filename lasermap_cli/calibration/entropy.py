"""Rényi quadratic entropy (RQE) of a point cloud, evaluated on closest points.

The crispness measure of Sheehan, Harrison & Newman, "Self-calibration for a 3D laser"
(IJRR 31(5), 2012, eq. 5–7): model the cloud as a Gaussian mixture with one isotropic
kernel of variance σ² per point; its Rényi entropy of order 2 has the closed form

    H[X] = −log( (1/N²) Σ_i Σ_j G(x_i − x_j, 2σ²I) ),
    G(d, 2σ²I) = (4πσ²)^(−3/2) · exp(−|d|² / (4σ²)),

which falls as the cloud gets sharper (points of different passes over one surface coincide).
As in Elseberg, Borrmann & Nüchter ("Algorithmic solutions for computing precise maximum
likelihood 3D point clouds from mobile laser scanning platforms", Remote Sensing 5, 2013,
sec. 4, and their semi-rigid SLAM / RQE calibration), the double sum is restricted to closest
points: a fixed subset of query points (one per voxel of the initial cloud, so N never changes
with the parameters), each paired with its nearest neighbours within a radius r of a few σ
whose time differs by at least t_d (about one scanner rotation), so a point is compared with
other passes over the same surface and never with its own scan line. The kernel terms beyond
r are small (exp(−r²/4σ²), 0.1 at r = 3σ). We normalise by the number of queries, a
constant, so H is the RQE of the query points against the cloud (up to the constant log N).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from lasermap_cli.geometry.bounds import column_max, column_min
from lasermap_cli.geometry.hashgrid import cell_keys

__all__ = [
    "ball_pairs",
    "gaussian_kernel_sum",
    "kernel_sum_sq",
    "neighbour_pairs",
    "renyi_entropy",
    "rqe",
    "rqe_from_pairs",
    "select_queries",
    "voxel_time_subset",
]

F64 = NDArray[np.float64]
IntArray = NDArray[np.int64]


def gaussian_kernel_sum(diff: F64, sigma: float, weights: F64 | None = None) -> float:
    """Σ w·G(d, 2σ²I) over the rows ``d`` of ``diff`` (N, 3) (Sheehan et al. 2012, eq. 6)."""
    d2 = diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1] + diff[:, 2] * diff[:, 2]
    return kernel_sum_sq(d2, sigma, weights)


def kernel_sum_sq(d2: F64, sigma: float, weights: F64 | None = None) -> float:
    """Σ w·G for squared pair distances ``d2``: G = (4πσ²)^(−3/2)·exp(−d²/4σ²)."""
    norm = (4.0 * math.pi * sigma * sigma) ** -1.5
    arg = d2 * (-1.0 / (4.0 * sigma * sigma))
    np.maximum(arg, -40.0, out=arg)  # exp(-40) ≈ 4e-18 ≈ 0; avoids the slow underflow path
    g = np.exp(arg, out=arg)
    # einsum, not BLAS: OpenBLAS threads cost milliseconds per call on a busy machine
    total = float(g.sum()) if weights is None else float(np.einsum("i,i->", g, weights))
    return norm * total


def rqe(kernel_sum: float, n_terms: int) -> float:
    """H = −log(Σ G / n_terms): the RQE of a kernel sum over a fixed number of pair slots."""
    return -math.log(max(kernel_sum / max(n_terms, 1), 1e-300))


def rqe_from_pairs(
    xyz: F64,
    first: IntArray,
    second: IntArray,
    sigma: float,
    n_terms: int,
    weights: F64 | None = None,
) -> float:
    """H = −log( Σ_pairs w·G(x_i − x_j, 2σ²I) / n_terms ) over the given index pairs."""
    return rqe(gaussian_kernel_sum(xyz[first] - xyz[second], sigma, weights), n_terms)


def _cell_keys(xyz: F64, voxel: float, times: F64 | None = None, block: float = 1.0) -> IntArray:
    """One int64 key per point for its voxel (and time block), packed when the ranges allow."""
    cells = np.floor(xyz / voxel).astype(np.int64)
    cols = [cells[:, 0], cells[:, 1], cells[:, 2]]
    if times is not None:
        cols.append(np.floor((times - times.min()) / block).astype(np.int64))
    key = np.zeros(len(xyz), dtype=np.int64)
    bits_used = 0
    for col in cols:
        col = col - col.min() if len(col) else col
        span = int(col.max()) + 1 if len(col) else 1
        bits = max(span - 1, 1).bit_length()
        bits_used += bits
        if bits_used > 62:
            break
        key = (key << bits) | col
    else:
        return key
    _, inverse = np.unique(np.column_stack(cols), axis=0, return_inverse=True)
    return inverse.astype(np.int64).reshape(-1)


def select_queries(xyz: F64, voxel: float, max_queries: int, rng: np.random.Generator) -> IntArray:
    """Indices of up to ``max_queries`` query points: one random point per ``voxel``-sized
    cell (so dense near-range surfaces do not dominate), then a random subset of the cells."""
    order = rng.permutation(len(xyz))
    _, first = np.unique(_cell_keys(xyz, voxel)[order], return_index=True)
    chosen = order[first]
    if len(chosen) > max_queries:
        chosen = rng.choice(chosen, size=max_queries, replace=False)
    return np.sort(chosen).astype(np.int64)


def voxel_time_subset(
    xyz: F64, times: F64, voxel: float, block: float, rng: np.random.Generator
) -> IntArray:
    """One random point per (``voxel`` cell, ``block``-second time block): a reference set
    whose density suits a kernel of σ ≈ voxel and that keeps every pass over a surface."""
    order = rng.permutation(len(xyz))
    return _first_per_key(_cell_keys(xyz, voxel, times, block), order)


def _first_per_key(keys: IntArray, order: IntArray) -> IntArray:
    """Sorted indices of the point of each key that comes first in ``order`` (a permutation):
    ``np.unique(keys[order], return_index=True)`` without its stable sort (half the time)."""
    if len(keys) == 0:
        return np.zeros(0, np.int64)
    rank = np.empty(len(order), np.int64)
    rank[order] = np.arange(len(order))
    by_key = np.argsort(keys)
    sorted_keys = keys[by_key]
    starts = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
    best = np.minimum.reduceat(rank[by_key], starts)
    return np.sort(order[best]).astype(np.int64)


def ball_pairs(
    queries: F64, query_times: F64, refs: F64, ref_times: F64, radius: float, min_dt: float
) -> tuple[IntArray, IntArray]:
    """Every (query, reference) index pair within ``radius`` whose times differ by at least
    ``min_dt``, sorted by query, then reference. A hash grid of cubes ``radius`` wide scanned
    in compiled code, queries in parallel: the k-d trees' ``sparse_distance_matrix`` it
    replaced ran on one core and was 28 % of the paper survey's calibration."""
    empty = np.zeros(0, np.int64)
    if len(queries) == 0 or len(refs) == 0:
        return empty, empty
    cell = max(float(radius), 1e-9)
    both = np.concatenate([queries, refs])
    lo, hi = column_min(both), column_max(both)
    ref_keys, span = cell_keys(refs, cell, lo, hi)
    query_keys, _ = cell_keys(queries, cell, lo, hi)
    order = np.argsort(ref_keys, kind="stable")
    args = (
        np.ascontiguousarray(queries, np.float64),
        np.ascontiguousarray(query_times, np.float64),
        query_keys,
        np.ascontiguousarray(refs, np.float64),
        np.ascontiguousarray(ref_times, np.float64),
        ref_keys[order],
        order,
        span,
        cell * cell if radius > 0 else 0.0,
        float(min_dt),
    )
    counts = _ball_scan(*args, np.zeros(0, np.int64), np.zeros(0, np.int64))
    starts = np.zeros(len(queries) + 1, np.int64)
    np.cumsum(counts, out=starts[1:])
    found = np.empty(int(starts[-1]), np.int64)
    _ball_scan(*args, starts, found)
    return np.repeat(np.arange(len(queries), dtype=np.int64), counts), found


@njit(cache=True, parallel=True)
def _ball_scan(
    queries: F64,
    query_times: F64,
    query_keys: IntArray,
    refs: F64,
    ref_times: F64,
    sorted_keys: IntArray,
    order: IntArray,
    span: IntArray,
    r2: float,
    min_dt: float,
    starts: IntArray,
    found: IntArray,
) -> IntArray:
    """Without ``starts``: the candidates per query. With them: each query's references into
    ``found[starts[q]:starts[q + 1]]``, sorted. The 27 cubes around a query are nine
    z-columns of three consecutive keys."""
    n = len(queries)
    counts = np.zeros(n, np.int64)
    fill = len(starts) > 0
    ny, nz = span[0], span[1]
    for q in prange(n):
        px, py, pz, pt = queries[q, 0], queries[q, 1], queries[q, 2], query_times[q]
        at = starts[q] if fill else 0
        c = 0
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                first = query_keys[q] + (dx * ny + dy) * nz - 1
                k = np.searchsorted(sorted_keys, first)
                while k < len(sorted_keys) and sorted_keys[k] <= first + 2:
                    j = order[k]
                    k += 1
                    if abs(ref_times[j] - pt) < min_dt:
                        continue
                    ex, ey, ez = refs[j, 0] - px, refs[j, 1] - py, refs[j, 2] - pz
                    if ex * ex + ey * ey + ez * ez <= r2:
                        if fill:
                            found[at + c] = j
                        c += 1
        counts[q] = c
        if fill:
            found[at : at + c] = np.sort(found[at : at + c])
    return counts


def neighbour_pairs(
    xyz: F64,
    times: F64,
    query_idx: IntArray,
    ref_idx: IntArray,
    *,
    radius: float,
    min_dt: float,
    max_neighbours: int,
    rng: np.random.Generator | None = None,
) -> tuple[IntArray, IntArray, F64]:
    """Closest-point pairs ``(query, reference, weight)``, indices into ``xyz``.

    Every reference point within ``radius`` of a query whose time differs from the query's by
    at least ``min_dt`` seconds is a candidate; a query with more than ``max_neighbours``
    candidates keeps a random ``max_neighbours`` of them, weighted by candidates / kept so the
    weighted kernel sum estimates the sum over all of them. The candidates come from
    `ball_pairs` in (query, reference) order, so the draw depends on the seed alone. (Random
    rather than nearest: a fixed set of nearest points would pin each query to its cluster's
    centre and resist the sliding along surfaces that a calibration needs; a random sample of
    the whole ball does not.)
    """
    empty = np.zeros(0, np.int64)
    if len(query_idx) == 0 or len(ref_idx) == 0:
        return empty, empty, np.zeros(0)
    rng = rng or np.random.default_rng(0)
    qi, rj = ball_pairs(
        xyz[query_idx], times[query_idx], xyz[ref_idx], times[ref_idx], radius, min_dt
    )
    if len(qi) == 0:
        return empty, empty, np.zeros(0)
    # by query, then at random within it: the pairs come sorted by query, so one sort of
    # query + U[0, 1) does it (np.lexsort of the two keys took 8x as long)
    order = np.argsort(qi + rng.random(len(qi)), kind="stable")
    qi, rj = qi[order], rj[order]
    counts = np.bincount(qi, minlength=len(query_idx))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    rank = np.arange(len(qi)) - starts[qi]
    keep = rank < max_neighbours
    qi, rj = qi[keep], rj[keep]
    weights = counts[qi] / np.minimum(counts[qi], max_neighbours)
    return query_idx[qi], ref_idx[rj], weights.astype(np.float64)


def renyi_entropy(
    xyz: F64,
    times: F64,
    query_idx: IntArray,
    *,
    sigma: float,
    radius: float | None = None,
    min_dt: float = 1.0,
    max_neighbours: int = 64,
    ref_idx: IntArray | None = None,
    seed: int = 0,
) -> float:
    """RQE of ``xyz`` on closest points (module docstring), pairs searched afresh.

    ``radius`` defaults to 3σ; ``ref_idx`` (the candidate neighbours) to every point.
    """
    r = 3.0 * sigma if radius is None else radius
    ref = np.arange(len(xyz), dtype=np.int64) if ref_idx is None else ref_idx
    first, second, weights = neighbour_pairs(
        xyz,
        times,
        query_idx,
        ref,
        radius=r,
        min_dt=min_dt,
        max_neighbours=max_neighbours,
        rng=np.random.default_rng(seed),
    )
    return rqe_from_pairs(xyz, first, second, sigma, len(query_idx), weights)
