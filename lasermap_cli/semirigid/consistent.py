"""Globally consistent scan matching (LUM) over rigid sections.

Borrmann, Elseberg, Lingemann, Nüchter, Hertzberg, "Globally consistent 3D mapping with scan
matching", RAS 56(2), 2008. For a link between sections j and k with closest-point pairs
``(a, b)``, midpoint ``u`` (centred map frame) and ``Δ = a − b``, the linearised residual is
``Δ + H (ξ_j − ξ_k)`` with ``H = [I | −[u]×]``. The link is summarised by ``M = Σ HᵀH`` and
``Z = Σ HᵀΔ`` (eq. 15–16); its estimate ``D̄ = −M⁻¹Z`` has covariance ``C = s² M⁻¹`` with
``s²`` the residual variance after the fit (eq. 17), i.e. information ``M / s²``. All links form
one block-sparse system (eq. 9) solved at once; pairs are recomputed and the step repeated.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.semirigid.linear import LinkTerms

__all__ = ["lum_links"]

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


def _cross_matrix(v: F64) -> F64:
    out = np.zeros((len(v), 3, 3))
    out[:, 0, 1], out[:, 0, 2] = -v[:, 2], v[:, 1]
    out[:, 1, 0], out[:, 1, 2] = v[:, 2], -v[:, 0]
    out[:, 2, 0], out[:, 2, 1] = -v[:, 1], v[:, 0]
    return out


def lum_links(
    section_a: I64,
    section_b: I64,
    points_a: F64,
    points_b: F64,
    weights: F64,
    *,
    min_pairs: int,
    min_sigma: float = 1e-3,
) -> tuple[LinkTerms, F64]:
    """LUM links between sections from point pairs (a in ``section_a``, b in ``section_b``).

    Returns the links with at least ``min_pairs`` pairs (information ``M/s²``, gradient
    ``Z/s²``) and the per-link residual σ ``s`` after the fit (metres)."""
    keep = section_a != section_b
    sa, sb = section_a[keep], section_b[keep]
    delta = (points_a - points_b)[keep]
    u = 0.5 * (points_a + points_b)[keep]
    w = weights[keep]
    flip = sa > sb
    delta[flip] *= -1.0
    lo, hi = np.minimum(sa, sb), np.maximum(sa, sb)
    n_sec = int(hi.max(initial=0)) + 1
    uniq, inv = np.unique(lo * n_sec + hi, return_inverse=True)
    L = len(uniq)

    def total(values: F64) -> F64:
        return np.bincount(inv, weights=w * values, minlength=L).astype(np.float64)

    m = total(np.ones(len(w)))
    count = np.bincount(inv, minlength=L).astype(np.int64)
    S = np.stack([total(u[:, i]) for i in range(3)], axis=1)
    UU = np.zeros((L, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            UU[:, i, j] = UU[:, j, i] = total(u[:, i] * u[:, j])
    uxd = np.cross(u, delta)
    Z = np.stack([total(delta[:, i]) for i in range(3)] + [total(uxd[:, i]) for i in range(3)], 1)
    dd = total(np.einsum("ij,ij->i", delta, delta))
    M = np.zeros((L, 6, 6))
    M[:, :3, :3] = m[:, None, None] * np.eye(3)
    M[:, :3, 3:] = -_cross_matrix(S)
    M[:, 3:, :3] = _cross_matrix(S)
    M[:, 3:, 3:] = np.trace(UU, axis1=1, axis2=2)[:, None, None] * np.eye(3) - UU
    good = count >= max(min_pairs, 3)
    M, Z, dd, m, count = M[good], Z[good], dd[good], m[good], count[good]
    uniq = uniq[good]
    # residual energy at the link optimum D̄ = −M⁻¹Z: Σ|Δ|² − Zᵀ M⁻¹ Z
    Mreg = M + 1e-9 * np.eye(6)
    D = np.linalg.solve(Mreg, Z[:, :, None])[:, :, 0]
    energy = np.maximum(dd - np.einsum("li,li->l", Z, D), 0.0)
    dof = np.maximum(3.0 * m - 6.0, 1.0)
    sigma = np.maximum(np.sqrt(energy / dof), min_sigma)
    s2 = sigma**2
    terms = LinkTerms(uniq // n_sec, uniq % n_sec, M / s2[:, None, None], Z / s2[:, None], count)
    return terms, sigma
