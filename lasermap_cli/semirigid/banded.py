"""Compiled kernels of the semi-rigid solve: banded Cholesky, its two triangular solves and the
preconditioned conjugate gradients that use them.

Why not LAPACK (``scipy.linalg.cholesky_banded``, ``cho_solve_banded``) and ``scipy.sparse.linalg.cg``:
the factor of a band 24 wide over ≈44k unknowns is ≈13 M multiply-adds, a few milliseconds, but
OpenBLAS hands each of its many tiny steps to its thread pool and the threads spin waiting for
each other — measured on the 2-core machine beside other processes (70 s paper-like survey, 7315
slices): 400–540 ms per factorisation in an idle moment and ≈2.4 s per call under load, against
25 ms with one BLAS thread; the 1-D dot products inside ``cg`` (threaded above 10k elements)
wait the same way. Here the factor, the solves and the dot products are plain compiled loops
(the factor as fast as single-threaded LAPACK, the solves within 1 ms of it), and so is the
product ``H p`` over the block-sparse rows (`_bsr_matvec`: rows in parallel, each 6 × 6 block
unrolled into six scalar sums; 16 ms against scipy's 27–31 ms on the paper survey's 1.2 M
blocks, where an early version that kept a small array per row was slower than scipy).

Storage is LAPACK's upper band form transposed to one row per column (``(n, u + 1)``, entry
``A[k, j]`` at ``[j, u + k − j]``), so that every inner loop reads contiguous memory.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numba import njit, prange
from numpy.typing import NDArray

__all__ = ["NotPositiveDefinite", "banded_cholesky", "banded_solve", "pcg"]

F64 = NDArray[np.float64]


class NotPositiveDefinite(ValueError):
    """The band handed to `banded_cholesky` is not positive definite."""


@njit(cache=True)
def _cholesky(columns: F64) -> int:
    """In place: the upper Cholesky factor ``U`` (``UᵀU = A``) of the band in ``columns``.
    Returns −1, or the first column whose pivot is not positive."""
    n, width = columns.shape
    u = width - 1
    for j in range(n):
        first = max(0, j - u)
        for k in range(first, j + 1):
            # s = A[k, j] − Σ_m U[m, k] U[m, j] over the rows m both columns hold
            s = columns[j, u + k - j]
            for m in range(first, k):
                s -= columns[k, u + m - k] * columns[j, u + m - j]
            if k < j:
                columns[j, u + k - j] = s / columns[k, u]
            else:
                if s <= 0.0:
                    return j
                columns[j, u] = np.sqrt(s)
    return -1


@njit(cache=True)
def _solve(columns: F64, b: F64) -> F64:
    """``x`` with ``UᵀU x = b`` for the factor of `_cholesky`."""
    n, width = columns.shape
    u = width - 1
    y = b.copy()
    for j in range(n):  # Uᵀ y = b, column j of U holds row j of Uᵀ
        s = y[j]
        for k in range(max(0, j - u), j):
            s -= columns[j, u + k - j] * y[k]
        y[j] = s / columns[j, u]
    for i in range(n - 1, -1, -1):  # U x = y, column by column from the last
        y[i] /= columns[i, u]
        xi = y[i]
        for k in range(max(0, i - u), i):
            y[k] -= columns[i, u + k - i] * xi
    return y


def banded_cholesky(ab: F64) -> F64:
    """The upper Cholesky factor of the symmetric band ``ab`` in LAPACK's upper storage
    (``(u + 1, n)``, ``A[i, j]`` at ``ab[u + i − j, j]``, as `scipy.linalg.cholesky_banded`
    takes it), in this module's ``(n, u + 1)`` layout for `banded_solve`."""
    columns = np.array(np.asarray(ab, np.float64).T, order="C")  # a copy, even when contiguous
    bad = _cholesky(columns)
    if bad >= 0:
        raise NotPositiveDefinite(f"the band is not positive definite (pivot {bad})")
    return columns


def banded_solve(factor: F64, b: F64) -> F64:
    """``x`` solving ``A x = b`` from the factor `banded_cholesky` returned."""
    return np.asarray(_solve(factor, np.ascontiguousarray(b, np.float64)))


@njit(cache=True)
def _dot(a: F64, b: F64) -> float:
    s = 0.0
    for i in range(len(a)):
        s += a[i] * b[i]
    return s


@njit(cache=True, parallel=True)
def _bsr_matvec(indptr: NDArray[np.int32], indices: NDArray[np.int32], data: F64, x: F64) -> F64:
    """``H x`` for ``H`` in block-sparse rows of 6 × 6 blocks (scipy's ``bsr_matrix`` arrays)."""
    rows = len(indptr) - 1
    y = np.empty(6 * rows)
    for r in prange(rows):
        a0 = a1 = a2 = a3 = a4 = a5 = 0.0
        for k in range(indptr[r], indptr[r + 1]):
            c = 6 * indices[k]
            x0, x1, x2, x3, x4, x5 = x[c], x[c + 1], x[c + 2], x[c + 3], x[c + 4], x[c + 5]
            d = data[k]
            a0 += (
                d[0, 0] * x0
                + d[0, 1] * x1
                + d[0, 2] * x2
                + d[0, 3] * x3
                + d[0, 4] * x4
                + d[0, 5] * x5
            )
            a1 += (
                d[1, 0] * x0
                + d[1, 1] * x1
                + d[1, 2] * x2
                + d[1, 3] * x3
                + d[1, 4] * x4
                + d[1, 5] * x5
            )
            a2 += (
                d[2, 0] * x0
                + d[2, 1] * x1
                + d[2, 2] * x2
                + d[2, 3] * x3
                + d[2, 4] * x4
                + d[2, 5] * x5
            )
            a3 += (
                d[3, 0] * x0
                + d[3, 1] * x1
                + d[3, 2] * x2
                + d[3, 3] * x3
                + d[3, 4] * x4
                + d[3, 5] * x5
            )
            a4 += (
                d[4, 0] * x0
                + d[4, 1] * x1
                + d[4, 2] * x2
                + d[4, 3] * x3
                + d[4, 4] * x4
                + d[4, 5] * x5
            )
            a5 += (
                d[5, 0] * x0
                + d[5, 1] * x1
                + d[5, 2] * x2
                + d[5, 3] * x3
                + d[5, 4] * x4
                + d[5, 5] * x5
            )
        y[6 * r] = a0
        y[6 * r + 1] = a1
        y[6 * r + 2] = a2
        y[6 * r + 3] = a3
        y[6 * r + 4] = a4
        y[6 * r + 5] = a5
    return y


def pcg(
    H: sp.bsr_matrix,
    b: F64,
    factor: F64,
    *,
    rtol: float,
    maxiter: int,
) -> tuple[F64, int, bool]:
    """Conjugate gradients on ``H x = b`` (``H`` symmetric positive definite) preconditioned by the banded factor ``factor`` (`banded_cholesky`), from ``x = 0`` until
    ``|r| ≤ rtol |b|`` — the iteration of `scipy.sparse.linalg.cg`. Returns ``(x, iterations,
    converged)``."""
    x = np.zeros_like(b)
    blocks_of_six = isinstance(H, sp.bsr_matrix) and H.blocksize == (6, 6)
    norm_b = np.sqrt(_dot(b, b))
    if norm_b == 0.0:
        return x, 0, True
    r = b.copy()
    p = np.zeros_like(b)
    rho_prev = 1.0
    for iteration in range(maxiter):
        if np.sqrt(_dot(r, r)) < rtol * norm_b:
            return x, iteration, True
        z = _solve(factor, r)
        rho = _dot(r, z)
        p = z if iteration == 0 else z + (rho / rho_prev) * p
        q = _bsr_matvec(H.indptr, H.indices, H.data, p) if blocks_of_six else np.asarray(H @ p)
        alpha = rho / _dot(p, q)
        x += alpha * p
        r -= alpha * q
        rho_prev = rho
    return x, maxiter, False
