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
from numpy.typing import NDArray
from scipy.spatial import cKDTree

__all__ = [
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
    _, first = np.unique(_cell_keys(xyz, voxel, times, block)[order], return_index=True)
    return np.sort(order[first]).astype(np.int64)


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
    weighted kernel sum estimates the sum over all of them. (Random rather than nearest: a
    fixed set of nearest points would pin each query to its cluster's centre and resist the
    sliding along surfaces that a calibration needs; a random sample of the whole ball does not.)
    """
    empty = np.zeros(0, np.int64)
    if len(query_idx) == 0 or len(ref_idx) == 0:
        return empty, empty, np.zeros(0)
    rng = rng or np.random.default_rng(0)
    q_tree = cKDTree(xyz[query_idx])
    r_tree = cKDTree(xyz[ref_idx])
    found = q_tree.sparse_distance_matrix(r_tree, radius, output_type="ndarray")
    qi = found["i"].astype(np.int64)
    rj = found["j"].astype(np.int64)
    valid = np.abs(times[query_idx][qi] - times[ref_idx][rj]) >= min_dt
    qi, rj = qi[valid], rj[valid]
    if len(qi) == 0:
        return empty, empty, np.zeros(0)
    order = np.lexsort((rng.random(len(qi)), qi))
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
