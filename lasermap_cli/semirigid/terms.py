"""The terms of the refinement's normal equations besides the point pairs.

Each adds to a `NormalEquations` over the current corrections ``C_i = (R_i, t_i)`` (the centred
map frame of `lasermap_cli.semirigid.poses`): the slice chain keeping consecutive nodes'
original relative motion, a weak prior holding each rig position near the input trajectory, the
floor plane (paper 002 §4.4: a horizontal plane below the scanner as an extra scan every pose
links to) and the gauge.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.semirigid.linear import Blend, NormalEquations, point_jacobians
from lasermap_cli.semirigid.poses import correction_steps

__all__ = ["chain_terms", "count_links", "gauge_terms", "ground_terms", "position_prior"]

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

GAUGE_WEIGHT = 1e12  # information of a held component: numerically fixed, still SPD


def gauge_terms(eq: NormalEquations, components: tuple[int, ...]) -> None:
    """Hold the ``components`` (0–2 translation, 3–5 rotation) of the first node's twist."""
    info = np.zeros((1, 6, 6))
    for c in components:
        info[0, c, c] = GAUGE_WEIGHT
    eq.add_unary(np.zeros(1, np.int64), info, np.zeros((1, 6)))


def _local_steps(R: F64, t: F64, pivots: F64) -> tuple[F64, F64]:
    """Steps ``d_i = Log(C_i⁻¹ C_{i+1})`` of consecutive corrections about the rig positions
    ``p_i`` and the matrices ``A_i = [[I, −[p_i]×], [0, I]]`` taking a map-frame twist to one
    about ``p_i`` — so that a rotation of the rig about itself is not penalised as a large
    translation of the map origin."""
    RD = np.einsum("nji,njk->nik", R[:-1], R[1:])
    tD = np.einsum("nji,nj->ni", R[:-1], t[1:] - t[:-1])
    d = np.concatenate(
        [np.einsum("nij,nj->ni", RD, pivots) + tD - pivots, correction_steps(R, t)[:, 3:]], axis=1
    )
    A = np.repeat(np.eye(6)[None], len(pivots), axis=0)
    p = pivots
    A[:, 0, 4], A[:, 0, 5] = p[:, 2], -p[:, 1]
    A[:, 1, 3], A[:, 1, 5] = -p[:, 2], p[:, 0]
    A[:, 2, 3], A[:, 2, 4] = p[:, 1], -p[:, 0]
    return d, A


def chain_terms(eq: NormalEquations, R: F64, t: F64, pivots: F64, dt: F64, sigma: F64) -> None:
    """Terms keeping consecutive nodes' original relative motion: ``e_iᵀ Λ_i e_i`` with
    ``e_i = A_i(ξ_{i+1} − ξ_i) + d_i``, ``Λ_i = diag(1/(σ²Δt_i))`` (a random walk of the
    correction, ``σ`` per map axis: x, y, z, then rotations about x, y, z), both taken about
    the rig position (`_local_steps`)."""
    n = len(dt)
    if n == 0:
        return
    d, A = _local_steps(R, t, pivots)
    lam = 1.0 / (np.maximum(dt, 1e-6)[:, None] * np.asarray(sigma, np.float64) ** 2)
    info = np.einsum("nki,nk,nkj->nij", A, lam, A)
    grad = -np.einsum("nki,nk,nk->ni", A, lam, d)
    lo = np.arange(n, dtype=np.int64)
    # residual −A(ξ_lo − ξ_hi) + d: J = −A, r = d → info AᵀΛA, grad −AᵀΛd
    eq.add_links(lo, lo + 1, info, grad)


def position_prior(eq: NormalEquations, R: F64, t: F64, t0: F64, sigma: float) -> None:
    """Weak terms ``|p_i − p0_i|²/σ²`` holding each rig position near the initial trajectory's
    (the planar SLAM is globally consistent in x, y; its constant height is the mean height):
    this anchors the slow modes the cloud cannot see — sliding along a corridor, a common height
    — while σ of a few cm leaves the gait's centimetre bob and sway to the point terms."""
    p = np.einsum("nij,nj->ni", R, t0) + t
    r = p - t0
    J = np.zeros((len(p), 3, 6))
    J[:, :, :3] = np.eye(3)
    # δp = δt + ω × p = δt − [p]× ω
    J[:, 0, 4], J[:, 0, 5] = p[:, 2], -p[:, 1]
    J[:, 1, 3], J[:, 1, 5] = -p[:, 2], p[:, 0]
    J[:, 2, 3], J[:, 2, 4] = p[:, 1], -p[:, 0]
    w = 1.0 / sigma**2
    eq.add_unary(
        np.arange(len(p), dtype=np.int64),
        w * np.einsum("nki,nkj->nij", J, J),
        w * np.einsum("nki,nk->ni", J, r),
    )


def ground_terms(
    eq: NormalEquations, slices: Blend, points: F64, floor_z: float, weights: F64
) -> None:
    """Point-to-plane terms ``w ((z − h) + J(ξ_slices − ξ_floor))²``, ``J = [e_z, u × e_z]``,
    to the floor plane: an extra node (the last) whose height is free and whose other
    components are held, so the plane levels the cloud while its height follows the position
    prior. ``slices``: the node (or the blend of two) each point moves with."""
    n = np.zeros_like(points)
    n[:, 2] = 1.0
    J = point_jacobians(n, points)
    floor = Blend(np.full(len(points), eq.n - 1, dtype=np.int64))
    eq.add_blended_terms(slices, floor, J, points[:, 2] - floor_z, weights)
    hold = np.zeros((1, 6, 6))
    for c in (0, 1, 3, 4, 5):
        hold[0, c, c] = GAUGE_WEIGHT
    eq.add_unary(np.array([eq.n - 1]), hold, np.zeros((1, 6)))


def count_links(a: I64, b: I64, n: int) -> int:
    """Distinct slice pairs among point pairs (slices ``a[k]``, ``b[k]``)."""
    keep = a != b
    key = np.sort(np.minimum(a, b)[keep] * n + np.maximum(a, b)[keep])
    return int(len(key) > 0) + int(np.count_nonzero(key[1:] != key[:-1]))
