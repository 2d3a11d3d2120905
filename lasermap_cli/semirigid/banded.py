"""Compiled kernels of the semi-rigid solve: banded Cholesky, its two triangular solves and the
preconditioned conjugate gradients that use them.

Why not LAPACK (``scipy.linalg.cholesky_banded``, ``cho_solve_banded``) and ``scipy.sparse.linalg.cg``:
the factor of a band 24 wide over ≈44k unknowns is ≈13 M multiply-adds, a few milliseconds, but
OpenBLAS hands each of its many tiny steps to its thread pool and the threads spin waiting for
each other — measured on the 2-core machine beside other processes (70 s paper-like survey, 7315
slices): 400–540 ms per factorisation in an idle moment and ≈2.4 s per call under load, against
25 ms with one BLAS thread; the 1-D dot products inside ``cg`` (threaded above 10k elements)
wait the same way. Here the factor, the solves and the dot products are plain compiled loops
(the factor as fast as single-threaded LAPACK, the solves within 1 ms of it); the product
``H p`` stays scipy's block-sparse one (no BLAS; a compiled ``prange`` version measured 3×
slower).

Storage is LAPACK's upper band form transposed to one row per column (``(n, u + 1)``, entry
``A[k, j]`` at ``[j, u + k − j]``), so that every inner loop reads contiguous memory.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numba import njit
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
        q = np.asarray(H @ p)
        alpha = rho / _dot(p, q)
        x += alpha * p
        r -= alpha * q
        rho_prev = rho
    return x, maxiter, False
