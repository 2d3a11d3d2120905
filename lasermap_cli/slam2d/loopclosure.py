"""Loop-closure verification: register one submap's points against an older submap's.

Candidates come from the caller (submap centres within a search radius, not neighbours in
time). Each is verified by point-to-line ICP over a KD-tree from the current estimate, then accepted by inlier voting: the share of the new submap's points that
lie within ``inlier_distance`` of the old submap must be high, the overlap large enough and the
registration well constrained in every direction (a corridor constrains only across its axis: the edge's information says so).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from lasermap_cli.slam2d.correlative import ScoreMap, correlative_search

__all__ = [
    "LoopMatch",
    "PointMap",
    "match_submaps",
    "match_submaps_lost",
    "point_map",
    "voxel_downsample",
]

F64 = NDArray[np.float64]


def voxel_downsample(points: F64, voxel: float) -> F64:
    """One point (the mean) per ``voxel``-sized square cell."""
    if len(points) == 0:
        return points.reshape(0, 2)
    cells = np.floor(points / voxel).astype(np.int64)
    cells -= cells.min(axis=0)
    keys = cells[:, 0] * (int(cells[:, 1].max()) + 1) + cells[:, 1]  # one integer per cell
    _, inv, counts = np.unique(keys, return_inverse=True, return_counts=True)
    sums = np.zeros((len(counts), 2))
    np.add.at(sums, inv, points)
    return sums / counts[:, None]


@dataclass(frozen=True)
class PointMap:
    """Points of a submap in its own frame, with unit normals and a KD-tree."""

    points: F64
    normals: F64
    tree: cKDTree


def point_map(points: F64, *, radius: float = 0.15, neighbours: int = 16) -> PointMap:
    """Normals from the principal axes of the (at most ``neighbours``) neighbours within
    ``radius`` (≥ 3 points); points whose neighbourhood is not line-like are left out."""
    tree = cKDTree(points)
    k = min(neighbours, len(points))
    dist, idx = tree.query(points, k=k, distance_upper_bound=radius)
    dist, idx = dist.reshape(len(points), k), idx.reshape(len(points), k)
    found = np.isfinite(dist)
    count = found.sum(axis=1)
    nb = np.where(found[:, :, None], points[np.minimum(idx, len(points) - 1)], 0.0)
    mean = nb.sum(axis=1) / np.maximum(count, 1)[:, None]
    centred = np.where(found[:, :, None], nb - mean[:, None, :], 0.0)
    cov = np.einsum("nki,nkj->nij", centred, centred)
    lam, vec = np.linalg.eigh(cov)
    good = (count >= 3) & (lam[:, 0] <= 0.1 * np.maximum(lam[:, 1], 1e-12))
    return PointMap(points=points[good], normals=vec[good, :, 0], tree=cKDTree(points[good]))


@dataclass(frozen=True)
class LoopMatch:
    """``T_old_new`` as (x, y, yaw) with the vote that accepted (or rejected) it."""

    relative: F64
    inlier_ratio: float
    inliers: int
    rms: float
    min_eigen: float  # second-smallest eigenvalue of JᵀJ per inlier (observability, ≤ 1)
    accepted: bool
    information: F64  # (3, 3) normalised JᵀJ per inlier in (x, y, yaw·radius) → (x, y, yaw)


def _icp(
    target: PointMap,
    src: F64,
    pose: F64,
    gates: tuple[float, ...],
    *,
    coarse_stride: int = 4,
    tolerance: float = 1e-4,
) -> tuple[F64, F64]:
    """Point-to-line ICP of ``src`` onto ``target`` through the shrinking ``gates`` (3 steps
    each, fewer once a step is below ``tolerance``); the gates before the last use every
    ``coarse_stride``-th source point (the coarse alignment needs no full density)."""
    coarse = src[:: max(1, coarse_stride)]
    for level, gate in enumerate(gates):
        pts = coarse if level < len(gates) - 1 and len(coarse) >= 50 else src
        for _ in range(3):
            q = _moved(pts, pose)
            d, idx = target.tree.query(q, distance_upper_bound=gate)
            ok = np.isfinite(d)
            if ok.sum() < 10:
                return pose, _moved(src, pose)
            m = target.points[idx[ok]]
            nrm = target.normals[idx[ok]]
            qo = q[ok]
            e = np.einsum("ij,ij->i", nrm, qo - m)
            arm = qo - pose[:2]
            J = np.column_stack(
                [nrm[:, 0], nrm[:, 1], nrm[:, 1] * arm[:, 0] - nrm[:, 0] * arm[:, 1]]
            )
            w = np.where(np.abs(e) < 0.03, 1.0, 0.03 / np.maximum(np.abs(e), 1e-12))
            # damping keeps the guess along directions the overlap does not observe
            H = (J * w[:, None]).T @ J + 1e-2 * len(e) * np.diag([1.0, 1.0, 0.0]) + 1e-9 * np.eye(3)
            g = (J * w[:, None]).T @ e
            step = np.linalg.solve(H, g)
            pose = pose - step
            if np.all(np.abs(step) < tolerance):
                break
    return pose, _moved(src, pose)


def _moved(points: F64, pose: F64) -> F64:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return points @ np.array([[c, s], [-s, c]]) + pose[:2]


def match_submaps(
    old: PointMap,
    new_points: F64,
    guess: F64,
    *,
    inlier_distance: float = 0.1,
    overlap_distance: float = 0.5,
    min_inlier_ratio: float = 0.7,
    min_inliers: int = 100,
    min_eigen: float = 0.05,
) -> LoopMatch:
    """Register ``new_points`` (new submap frame) onto ``old`` starting at ``guess`` (T_old_new).

    Votes: of the new points within ``overlap_distance`` of the old submap after alignment, the
    share within ``inlier_distance`` must reach ``min_inlier_ratio`` (and at least
    ``min_inliers`` points); the second-smallest eigenvalue of the point-to-line JᵀJ per inlier
    (x, y, and yaw scaled by the submap radius) must exceed ``min_eigen``: one unobservable
    direction (a corridor's axis) is allowed, and `LoopMatch.information` carries it with its
    small weight into the pose graph.

    One start suffices: the first gate (1 m) takes the registration from the drift of a few
    submaps into its basin. (Restarts at ±4° of heading, tried on 24 sample and 10 paper walks,
    accepted 42 of 2827 edges more for 46 % more registrations (paper seed 0), and changed
    the ATE of no walk by more than a millimetre but one that loses track anyway, by 5 mm.)
    """
    pose0 = np.asarray(guess, np.float64).copy()
    if len(old.points) < 10 or len(new_points) < 10:
        return LoopMatch(pose0, 0.0, 0, math.inf, 0.0, False, np.zeros((3, 3)))
    centre = new_points.mean(axis=0)
    radius = max(float(np.sqrt(((new_points - centre) ** 2).sum(axis=1).mean())), 1.0)
    pose, q = _icp(old, new_points, pose0, (1.0, 0.5, 0.25, 0.1))
    d, idx = old.tree.query(q, distance_upper_bound=overlap_distance)
    over = np.isfinite(d)
    inl = d < inlier_distance
    n_over, n_in = int(over.sum()), int(inl.sum())
    ratio = n_in / n_over if n_over else 0.0
    if n_in < 3:
        return LoopMatch(pose, ratio, n_in, math.inf, 0.0, False, np.zeros((3, 3)))
    nrm = old.normals[idx[inl]]
    arm = (q[inl] - pose[:2]) / radius
    J = np.column_stack([nrm[:, 0], nrm[:, 1], nrm[:, 1] * arm[:, 0] - nrm[:, 0] * arm[:, 1]])
    e = np.einsum("ij,ij->i", nrm, q[inl] - old.points[idx[inl]])
    M = J.T @ J / n_in
    eig = float(np.linalg.eigvalsh(M)[1])
    rms = float(np.sqrt(np.mean(e * e)))
    S = np.diag([1.0, 1.0, 1.0 / radius])
    ok = ratio >= min_inlier_ratio and n_in >= min_inliers and eig >= min_eigen
    return LoopMatch(pose, ratio, n_in, rms, eig, ok, S @ M @ S)


def match_submaps_lost(
    old: PointMap,
    new_points: F64,
    guess: F64,
    window: tuple[float, float],
    *,
    cell_size: float = 0.05,
    truncation: float = 0.1,
    inlier_distance: float = 0.1,
    min_inlier_ratio: float = 0.7,
    min_inliers: int = 100,
) -> LoopMatch:
    """`match_submaps` when ``guess`` is known only to ±``window`` = (m, rad): the pose within
    it that best places the new points on the old submap's likelihood (`correlative_search`
    over a grid of its points: exhaustive, by branch and bound), then verified as
    `match_submaps` from there. A submap begun after a lost track is where the walk went while
    nothing matched: its loops lie outside any registration's basin from the held pose.
    With a zero window it is `match_submaps` itself."""
    verify = partial(
        match_submaps,
        old,
        new_points,
        inlier_distance=inlier_distance,
        min_inlier_ratio=min_inlier_ratio,
        min_inliers=min_inliers,
    )
    half_xy, half_yaw = window
    if (half_xy <= 0 and half_yaw <= 0) or len(old.points) < 10 or len(new_points) < 10:
        return verify(guess)
    # at twice the tracking grid's cell and band: the search need only land in the basin of
    # the verification's ICP (first gate 1 m), and a window of metres is 8× cheaper so
    coarse = 2.0 * cell_size
    scores = ScoreMap.of_points(old.points, coarse, 2.0 * truncation)
    found = correlative_search(
        scores,
        new_points,
        np.asarray(guess, np.float64),
        window_xy=max(half_xy, coarse),
        window_yaw=min(math.pi, max(half_yaw, 0.0)),
        max_points=200,
    )
    start = guess if found is None else found.pose
    return verify(start)
