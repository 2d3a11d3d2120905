"""Slice poses as arrays: interpolation of points between poses and small-twist updates.

Every pose is ``T_map_base`` at a node time, held as rotations ``R`` (N, 3, 3) and translations
``t`` (N, 3) in a *centred* map frame (the survey centre subtracted) so that rotations of the
linearised updates act about a point near the data (conditioning of ``H = [I | −[u]×]``).

An update is a twist ``ξ = (δt, ω)`` per pose applied on the left in the map frame:
``R ← Exp(ω) R``, ``t ← Exp(ω) t + δt``; a map point ``u`` moves to ``u + δt + ω × u``
(Borrmann et al. 2008, the linearisation behind ``H``).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

__all__ = [
    "apply_twists",
    "blend_points",
    "correction_steps",
    "interpolate_points",
    "node_interval",
]

F64 = NDArray[np.float64]


def node_interval(node_times: F64, times: F64) -> tuple[NDArray[np.intp], F64]:
    """For each time the node interval ``[i, i+1]`` around it and the fraction ``α`` into it
    (clamped to the first and last interval; ``i = 0, α = 0`` with a single node)."""
    n = len(node_times)
    if n == 1:
        return np.zeros(len(times), np.intp), np.zeros(len(times))
    i = np.clip(np.searchsorted(node_times, times, side="right") - 1, 0, n - 2)
    alpha = (times - node_times[i]) / (node_times[i + 1] - node_times[i])
    return i, np.clip(alpha, 0.0, 1.0)


@njit(cache=True, parallel=True)
def _interpolate(
    R: F64, t: F64, steps: F64, lo: NDArray[np.intp], alpha: F64, points: F64, out: F64
) -> None:
    """`interpolate_points`' per-point work: Rodrigues' rotation by ``α · steps[lo]``, then
    ``R[lo]`` and the blended translation, into ``out``."""
    last = len(t) - 1
    for k in prange(len(points)):
        i = lo[k]
        a = alpha[k]
        wx, wy, wz = a * steps[i, 0], a * steps[i, 1], a * steps[i, 2]
        px, py, pz = points[k, 0], points[k, 1], points[k, 2]
        angle = np.sqrt(wx * wx + wy * wy + wz * wz)
        if angle < 1e-12:  # first order: p + ω × p
            qx = px + (wy * pz - wz * py)
            qy = py + (wz * px - wx * pz)
            qz = pz + (wx * py - wy * px)
        else:
            ux, uy, uz = wx / angle, wy / angle, wz / angle
            c, s = np.cos(angle), np.sin(angle)
            d = (ux * px + uy * py + uz * pz) * (1.0 - c)
            qx = px * c + (uy * pz - uz * py) * s + ux * d
            qy = py * c + (uz * px - ux * pz) * s + uy * d
            qz = pz * c + (ux * py - uy * px) * s + uz * d
        j = min(i + 1, last)
        for r in range(3):
            origin = t[i, r] + a * (t[j, r] - t[i, r])
            out[k, r] = R[i, r, 0] * qx + R[i, r, 1] * qy + R[i, r, 2] * qz + origin


def interpolate_points(node_times: F64, R: F64, t: F64, times: F64, points_base: F64) -> F64:
    """Map points ``T_map_base(time) · p_base``, the pose interpolated between the two nodes
    around each point's own time (Slerp + linear; clamped outside the node times). Compiled,
    points in parallel: the array version's temporaries (gathered rotations, cross products)
    made placing the paper survey's 14.6 M points cost ≈6 s, twice per refine."""
    if len(R) > 1:
        steps = Rotation.from_matrix(np.einsum("nji,njk->nik", R[:-1], R[1:])).as_rotvec()
    else:
        steps = np.zeros((1, 3))
    lo, alpha = node_interval(node_times, times)
    if len(R) == 1:
        alpha = np.zeros(len(times))
    out = np.empty((len(times), 3))
    _interpolate(
        np.ascontiguousarray(R, np.float64),
        np.ascontiguousarray(t, np.float64),
        np.ascontiguousarray(steps, np.float64),
        np.ascontiguousarray(lo, np.intp),
        np.ascontiguousarray(alpha, np.float64),
        np.ascontiguousarray(points_base, np.float64),
        out,
    )
    return out


@njit(cache=True, parallel=True)
def _blend_points(R: F64, t: F64, lo: NDArray[np.int64], alpha: F64, points: F64) -> F64:
    out = np.empty_like(points)
    for k in prange(len(points)):
        i = lo[k]
        a = alpha[k]
        for r in range(3):
            pa = t[i, r]
            pb = t[i + 1, r]
            for c in range(3):
                pa += R[i, r, c] * points[k, c]
                pb += R[i + 1, r, c] * points[k, c]
            out[k, r] = pa + a * (pb - pa)
    return out


def blend_points(R: F64, t: F64, lo: NDArray[np.int64], alpha: F64, points: F64) -> F64:
    """``(1 − α) C_lo p + α C_lo+1 p`` per point: each moved by the blend of the corrections
    ``C = (R, t)`` of the two nodes around it. Compiled, points in parallel: the gathered
    (P, 3, 3) rotations of the array version cost ≈200 MB and 0.3 s per million points."""
    return np.asarray(
        _blend_points(
            np.ascontiguousarray(R, np.float64),
            np.ascontiguousarray(t, np.float64),
            np.ascontiguousarray(lo, np.int64),
            np.ascontiguousarray(alpha, np.float64),
            np.ascontiguousarray(points, np.float64),
        )
    )


def apply_twists(R: F64, t: F64, xi: F64) -> tuple[F64, F64]:
    """Poses after the left update ``Exp(ξ)`` (``ξ = (δt, ω)``, (N, 6)) in the centred map frame."""
    dR = Rotation.from_rotvec(xi[:, 3:]).as_matrix()
    return np.einsum("nij,njk->nik", dR, R), np.einsum("nij,nj->ni", dR, t) + xi[:, :3]


def correction_steps(R: F64, t: F64) -> F64:
    """``d_i = Log(C_i⁻¹ C_{i+1})`` of consecutive corrections ``C = (R, t)``, (N−1, 6) as
    (translation, rotation vector): zero where consecutive slices keep their original relative
    motion (the correction is the same for both)."""
    RD = np.einsum("nji,njk->nik", R[:-1], R[1:])
    tD = np.einsum("nji,nj->ni", R[:-1], t[1:] - t[:-1])
    return np.concatenate([tD, Rotation.from_matrix(RD).as_rotvec()], axis=1)
