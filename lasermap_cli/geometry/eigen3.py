"""Eigen-decomposition of many symmetric 3 × 3 matrices in closed form (point normals).

`numpy.linalg.eigh` on a stack of 3 × 3 matrices calls LAPACK once per matrix; for millions of
neighbourhood covariances the closed form is about 3× faster (in double precision): the
eigenvalues by the trigonometric solution of the characteristic cubic (Smith 1961, "Eigenvalues
of a symmetric 3 × 3 matrix"), the eigenvector of the smallest one as the longest cross product
of two rows of ``A − λ₃I`` (Kopp 2008, "Efficient numerical diagonalization of hermitian 3 × 3
matrices"). Computed in float64 whatever the input: in float32 two nearly equal small
eigenvalues (a line of points) lose half the digits through the arccos. Where λ₃ is not simple
(a line, a blob) the vector is arbitrary, as it is from ``eigh``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["symmetric3_eigen"]

F64 = NDArray[np.float64]


def symmetric3_eigen(
    xx: NDArray[np.floating],
    yy: NDArray[np.floating],
    zz: NDArray[np.floating],
    xy: NDArray[np.floating],
    xz: NDArray[np.floating],
    yz: NDArray[np.floating],
) -> tuple[F64, F64]:
    """Eigenvalues ``(n, 3)`` in ascending order and unit eigenvectors ``(n, 3)`` of the smallest,
    of the symmetric matrices with the given entries (each ``(n,)``)."""
    xx, yy, zz, xy, xz, yz = (np.asarray(v, np.float64) for v in (xx, yy, zz, xy, xz, yz))
    third = (xx + yy + zz) * (1.0 / 3.0)
    a, b, c = xx - third, yy - third, zz - third
    p = np.sqrt((a * a + b * b + c * c + 2.0 * (xy * xy + xz * xz + yz * yz)) * (1.0 / 6.0))
    det = a * (b * c - yz * yz) - xy * (xy * c - yz * xz) + xz * (xy * yz - b * xz)
    tiny = np.finfo(np.float64).tiny
    half_det = 0.5 * det / np.maximum(p, tiny**0.25) ** 3
    phi = np.arccos(np.clip(half_det, -1.0, 1.0)) * (1.0 / 3.0)
    largest = third + 2.0 * p * np.cos(phi)
    smallest = third + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    middle = 3.0 * third - largest - smallest
    # rows (d0, xy, xz), (xy, d1, yz), (xz, yz, d2) of A − λ₃I span the plane ⟂ the eigenvector
    d0, d1, d2 = xx - smallest, yy - smallest, zz - smallest
    crosses = (
        np.stack([xy * yz - xz * d1, xz * xy - d0 * yz, d0 * d1 - xy * xy]),
        np.stack([xy * d2 - xz * yz, xz * xz - d0 * d2, d0 * yz - xy * xz]),
        np.stack([d1 * d2 - yz * yz, yz * xz - xy * d2, xy * yz - d1 * xz]),
    )
    vector, norm2 = crosses[0], (crosses[0] ** 2).sum(axis=0)
    for other in crosses[1:]:
        n2 = (other**2).sum(axis=0)
        longer = n2 > norm2
        vector = np.where(longer, other, vector)
        norm2 = np.where(longer, n2, norm2)
    degenerate = norm2 <= tiny
    vector = np.where(degenerate, np.array([[0.0], [0.0], [1.0]]), vector)
    vector = vector / np.sqrt(np.where(degenerate, 1.0, norm2))
    return np.stack([smallest, middle, largest], axis=1), vector.T
