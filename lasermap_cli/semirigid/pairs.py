"""Closest-point pairs between points recorded far apart in time, and local surface normals.

Pairs are only formed between points at least ``min_separation`` seconds apart (Elseberg et
al. 2013: points of the same sweep carry no information about the trajectory error). One k-d
tree holds all points; each point's ``k`` nearest neighbours are searched and the nearest one far
enough in time is its partner. Where all ``k`` lie within the match distance but none is far
enough (a point's own densely sampled sweep crowds the list), the search is repeated for those
points with four times as many neighbours — so the result is the exact nearest far partner.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from lasermap_cli.geometry.eigen3 import symmetric3_eigen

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


def closest_pairs(
    points: F64,
    times: F64,
    *,
    max_distance: float,
    min_separation: float,
    neighbours: int = 8,
    max_neighbours: int = 1024,
    workers: int = -1,
) -> tuple[I64, I64, F64]:
    """For each point its closest partner within ``max_distance`` recorded at least
    ``min_separation`` s apart: ``(index_a, index_b, distance)`` (points without one left out).

    ``neighbours``: the first search's list length, grown ×4 for crowded points up to
    ``max_neighbours`` (beyond it a crowded point is left without a partner)."""
    n = len(points)
    if n < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    tree = _tree(points)
    best = np.full(n, np.inf)
    partner = np.full(n, -1, np.int64)
    query = np.arange(n)
    k = neighbours
    while len(query):
        k = min(k, n)
        dist, idx = tree.query(
            points[query], k=k, distance_upper_bound=max_distance, workers=workers
        )
        dist, idx = dist.reshape(len(query), k), idx.reshape(len(query), k)
        found = np.isfinite(dist)
        cand = np.where(found, idx, 0)
        far = found & (np.abs(times[cand] - times[query][:, None]) >= min_separation)
        hit = far.any(axis=1)
        j = np.argmax(far, axis=1)  # the nearest far neighbour (lists are sorted by distance)
        rows = np.flatnonzero(hit)
        best[query[rows]] = dist[rows, j[rows]]
        partner[query[rows]] = cand[rows, j[rows]]
        crowded = ~hit & found[:, -1]
        if k >= min(max_neighbours, n):
            break
        query = query[crowded]
        k *= 4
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


def estimate_normals(points: F64, neighbourhood: I64) -> tuple[F64, F64]:
    """Unit normals and planarity ``(λ₂ − λ₃)/λ₁`` (eigenvalues λ₁ ≥ λ₂ ≥ λ₃ of the
    neighbourhood's covariance; 1 = a flat patch, 0 = a line or a blob — a line of points, such
    as one scan line, would give any normal about itself) from the points ``neighbourhood``
    (n, k) indexes. The covariances in single precision (µm at 100 m from the centre: ample
    for a normal, half the memory traffic), their eigen-decomposition in closed form
    (`symmetric3_eigen`)."""
    local = np.ascontiguousarray((points - points.mean(axis=0)).T, dtype=np.float32)
    nb = local[:, neighbourhood]  # (3, n, k): each coordinate contiguous
    k = neighbourhood.shape[1]
    nb -= (np.einsum("cnk->cn", nb) / k)[..., None]  # einsum: a fast sum over a short axis
    x, y, z = nb
    values, normals = symmetric3_eigen(
        np.einsum("nk,nk->n", x, x),
        np.einsum("nk,nk->n", y, y),
        np.einsum("nk,nk->n", z, z),
        np.einsum("nk,nk->n", x, y),
        np.einsum("nk,nk->n", x, z),
        np.einsum("nk,nk->n", y, z),
    )
    planarity = (values[:, 1] - values[:, 0]) / np.maximum(values[:, 2], 1e-30)
    return normals, planarity
