"""RANSAC pre-registration of a scene scan against the model scan (2-point rigid 2D hypotheses).

Following the TSD-SLAM reference's RANSAC matching (May et al., OBVIOUS; Fischler & Bolles
1981): each iteration draws two model points, searches scene point pairs whose distance agrees
(within ``pair_tolerance``) and which lie within the admissible motion of them, computes the rigid
2D transform of each pair (angle of the two segments, then the translation) and rates it by its
inliers (scene points with a model point within ``inlier_distance``; points outside the model's
overlap do not count) and their squared error. The hypotheses of all iterations are rated in one
vectorised pass; the identity (the prediction itself) always competes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

__all__ = ["RansacResult", "ransac_2d"]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class RansacResult:
    """Correction ``q' = R(angle)(q − centre) + centre + translation`` of the scene (map frame)."""

    angle: float
    translation: F64  # (2,)
    inliers: int
    error: float  # mean squared distance of the inliers, m²
    hypotheses: int  # hypotheses rated (the identity included)


def _apply(angle: F64, trans: F64, centre: F64, pts: F64) -> F64:
    """(H, N, 2) points of every hypothesis."""
    c = np.cos(angle)[:, None]
    s = np.sin(angle)[:, None]
    d = pts - centre
    x = c * d[None, :, 0] - s * d[None, :, 1] + centre[0] + trans[:, 0:1]
    y = s * d[None, :, 0] + c * d[None, :, 1] + centre[1] + trans[:, 1:2]
    return np.stack([x, y], axis=-1)


def ransac_2d(
    model: F64,
    scene: F64,
    centre: F64,
    distance: Callable[[F64], F64],
    rng: np.random.Generator,
    *,
    iterations: int = 50,
    max_translation: float = 0.3,
    max_rotation: float = math.radians(15.0),
    pair_tolerance: float = 0.05,
    min_pair_distance: float = 0.5,
    inlier_distance: float = 0.1,
    per_iteration: int = 4,
) -> RansacResult:
    """Best rigid correction of ``scene`` onto ``model`` (both (N, 2), map frame, subsampled).

    ``centre`` is the predicted sensor position (rotations pivot there); ``distance`` maps
    (K, 2) points to the distance of their nearest model point (inf outside the overlap).
    Corrections beyond ``max_translation`` (m) or ``max_rotation`` (rad) are not admissible.
    """
    angles = [0.0]
    trans = [np.zeros(2)]
    if len(model) >= 2 and len(scene) >= 2 and iterations > 0:
        tree = cKDTree(scene)
        i1 = rng.integers(0, len(model), 4 * iterations)
        i2 = rng.integers(0, len(model), 4 * iterations)
        dm = np.hypot(*(model[i2] - model[i1]).T)
        good = np.flatnonzero(dm >= min_pair_distance)[:iterations]
        i1, i2, dm = i1[good], i2[good], dm[good]
        r1 = max_translation + np.hypot(*(model[i1] - centre).T) * max_rotation
        r2 = max_translation + np.hypot(*(model[i2] - centre).T) * max_rotation
        balls1 = tree.query_ball_point(model[i1], r1)
        balls2 = tree.query_ball_point(model[i2], r2)
        for h in range(len(good)):
            b1 = np.asarray(balls1[h], np.intp)
            b2 = np.asarray(balls2[h], np.intp)
            if len(b1) == 0 or len(b2) == 0:
                continue
            diff = scene[b2][None, :, :] - scene[b1][:, None, :]
            ds = np.hypot(diff[..., 0], diff[..., 1])
            cand = np.argwhere(np.abs(ds - dm[h]) < pair_tolerance)
            if len(cand) == 0:
                continue
            if len(cand) > per_iteration:
                cand = cand[rng.choice(len(cand), per_iteration, replace=False)]
            s1 = scene[b1[cand[:, 0]]]
            s2 = scene[b2[cand[:, 1]]]
            m1, m2 = model[i1[h]], model[i2[h]]
            vs = s2 - s1
            vm = m2 - m1
            ang = math.atan2(vm[1], vm[0]) - np.arctan2(vs[:, 1], vs[:, 0])
            ang = np.mod(ang + math.pi, 2 * math.pi) - math.pi
            mid_s = 0.5 * (s1 + s2) - centre
            mid_m = 0.5 * (m1 + m2) - centre
            c, s = np.cos(ang), np.sin(ang)
            t = mid_m - np.column_stack(
                [c * mid_s[:, 0] - s * mid_s[:, 1], s * mid_s[:, 0] + c * mid_s[:, 1]]
            )
            ok = (np.abs(ang) <= max_rotation) & (np.hypot(t[:, 0], t[:, 1]) <= max_translation)
            angles.extend(ang[ok].tolist())
            trans.extend(t[ok])
    angle_arr = np.asarray(angles)
    trans_arr = np.asarray(trans).reshape(-1, 2)
    moved = _apply(angle_arr, trans_arr, centre, scene)
    d = distance(moved.reshape(-1, 2)).reshape(len(angle_arr), len(scene))
    inl = d < inlier_distance
    count = inl.sum(axis=1)
    sq = np.where(inl, d * d, 0.0).sum(axis=1)
    # most inliers first, then least squared error
    score = count - sq / (inlier_distance**2 * max(len(scene), 1) + 1e-12)
    best = int(np.argmax(score))
    return RansacResult(
        angle=float(angle_arr[best]),
        translation=trans_arr[best].copy(),
        inliers=int(count[best]),
        error=float(sq[best] / max(count[best], 1)),
        hypotheses=len(angle_arr),
    )
