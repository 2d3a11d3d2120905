"""Closest-point pairs between points recorded far apart in time, and local surface normals.

Pairs are only formed between points at least ``min_separation`` seconds apart (Elseberg et
al. 2013: points of the same sweep carry no information about the trajectory error). Time is cut
into blocks of that length; for each bit of the block number the points are split in two sets,
and each set queries a k-d tree of the other. Any two blocks differ in some bit, so every pair of
far-apart points is reachable while a point's own, densely sampled sweep never crowds the
neighbour lists.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

__all__ = ["closest_pairs", "estimate_normals", "time_blocks"]

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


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
    neighbours: int = 4,
    workers: int = -1,
) -> tuple[I64, I64, F64]:
    """For each point its closest partner within ``max_distance`` recorded at least
    ``min_separation`` s apart: ``(index_a, index_b, distance)`` (points without one left out)."""
    n = len(points)
    best = np.full(n, np.inf)
    partner = np.full(n, -1, np.int64)
    if n < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    blocks = time_blocks(times, min_separation)
    bits = max(int(blocks.max()).bit_length(), 1) if blocks.max() > 0 else 0
    for bit in range(bits):
        side = (blocks >> bit) & 1
        for s in (0, 1):
            query = np.flatnonzero(side == s)
            target = np.flatnonzero(side != s)
            if len(query) == 0 or len(target) == 0:
                continue
            tree = cKDTree(points[target])
            k = min(neighbours, len(target))
            dist, idx = tree.query(
                points[query], k=k, distance_upper_bound=max_distance, workers=workers
            )
            dist = dist.reshape(len(query), k)
            idx = idx.reshape(len(query), k)
            found = np.isfinite(dist)
            cand = np.where(found, target[np.minimum(idx, len(target) - 1)], -1)
            far = found & (np.abs(times[cand] - times[query][:, None]) >= min_separation)
            dist = np.where(far, dist, np.inf)
            j = np.argmin(dist, axis=1)
            d = dist[np.arange(len(query)), j]
            better = d < best[query]
            best[query[better]] = d[better]
            partner[query[better]] = cand[np.arange(len(query)), j][better]
    ok = np.flatnonzero(partner >= 0)
    return ok.astype(np.int64), partner[ok], best[ok]


def estimate_normals(
    points: F64, groups: I64, *, neighbours: int = 10, workers: int = -1
) -> tuple[F64, F64]:
    """Unit normals and planarity (1 − 3·λ_min/Σλ, 1 = flat) from the ``neighbours`` closest
    points of the same group (e.g. the same time block, so that misaligned passes don't mix)."""
    normals = np.zeros_like(points)
    planarity = np.zeros(len(points))
    order = np.argsort(groups, kind="stable")
    cuts = np.flatnonzero(np.diff(groups[order])) + 1
    for members in np.split(order, cuts):
        if len(members) < 3:
            continue
        local = points[members]
        k = min(neighbours, len(members))
        _, idx = cKDTree(local).query(local, k=k, workers=workers)
        nb = local[idx]  # (m, k, 3)
        centred = nb - nb.mean(axis=1, keepdims=True)
        cov = np.einsum("mki,mkj->mij", centred, centred) / k
        values, vectors = np.linalg.eigh(cov)
        normals[members] = vectors[:, :, 0]
        total = np.maximum(values.sum(axis=1), 1e-18)
        planarity[members] = 1.0 - 3.0 * values[:, 0] / total
    return normals, planarity
