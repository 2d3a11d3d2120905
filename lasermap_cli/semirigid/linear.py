"""The block-sparse normal equations over pose twists and how they are solved.

Each term is quadratic in twists ``ξ`` (6 per node). A *link* between nodes ``a < b`` whose
residuals depend on ``ξ_a − ξ_b`` with information ``M`` and gradient ``g`` adds ``M`` to the
diagonal blocks, ``−M`` to the two off-diagonal ones and ``∓g`` to the right-hand side (the LUM
system of Borrmann et al. 2008, eq. (7)–(9); the semi-rigid system of Elseberg et al. 2013 has the
same shape with one node per slice). With the gauge fixed the matrix is symmetric positive
definite: block-tridiagonal (the slice chain) plus the links between slices far apart in time.

Solver: conjugate gradients preconditioned by the *banded Cholesky* factor
(`scipy.linalg.cholesky_banded`, bandwidth 11) of the block-tridiagonal part. scipy has no sparse
Cholesky (scikit-sparse/CHOLMOD ships only a source package needing SuiteSparse headers), and
SuperLU in symmetric mode (kept as ``method="lu"``) suffers fill-in from the many links: ≈10 s per
solve at 15k unknowns, far too slow for the 116k of the paper-sized survey, while the
preconditioned CG needs O(n) memory and about 150 products with the block-sparse (BSR) matrix,
≈30 ms each there (a quarter faster than CSR).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.linalg import cho_solve_banded, cholesky_banded
from scipy.sparse.linalg import LinearOperator, cg, splu

__all__ = ["LinkTerms", "NormalEquations", "link_terms", "point_jacobians"]

logger = logging.getLogger(__name__)

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

# upper-triangle entries of a symmetric 6×6 block
_IU = np.triu_indices(6)


def point_jacobians(normals: F64, u: F64) -> F64:
    """Point-to-plane Jacobians ``J = [n, u × n]`` of ``nᵀ(δt + ω × u)`` (N, 6)."""
    return np.concatenate([normals, np.cross(u, normals)], axis=1)


@dataclass(frozen=True)
class LinkTerms:
    """Aggregated links: node pairs ``lo < hi``, information (L, 6, 6), gradient (L, 6), counts."""

    lo: I64
    hi: I64
    info: F64
    grad: F64
    count: I64


def link_terms(node_a: I64, node_b: I64, J: F64, r0: F64, w: F64) -> LinkTerms:
    """Aggregate point terms ``w (r0 + J(ξ_a − ξ_b))²`` into one block per node pair."""
    keep = node_a != node_b
    a, b, J, r0, w = node_a[keep], node_b[keep], J[keep], r0[keep], w[keep]
    sign = np.where(a < b, 1.0, -1.0)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    n_nodes = int(max(hi.max(initial=0), 0)) + 1
    key = lo * n_nodes + hi
    uniq, inv = np.unique(key, return_inverse=True)
    L = len(uniq)
    Js = J * sign[:, None]
    info = np.zeros((L, 6, 6))
    for i, j in zip(*_IU, strict=True):
        v = np.bincount(inv, weights=w * Js[:, i] * Js[:, j], minlength=L)
        info[:, i, j] = v
        info[:, j, i] = v
    grad = np.stack(
        [np.bincount(inv, weights=w * Js[:, i] * r0, minlength=L) for i in range(6)], axis=1
    ).astype(np.float64)
    count = np.bincount(inv, minlength=L).astype(np.int64)
    return LinkTerms(uniq // n_nodes, uniq % n_nodes, info, grad, count)


def _accumulate(target: F64, index: I64, values: F64) -> None:
    """``target[index] += values`` with repeated indices (bincount per entry; np.add.at is slow)."""
    if len(index) == 0:
        return
    n = len(target)
    flat_t = target.reshape(n, -1)
    flat_v = values.reshape(len(index), -1)
    for k in range(flat_t.shape[1]):
        flat_t[:, k] += np.bincount(index, weights=flat_v[:, k], minlength=n)


@dataclass
class NormalEquations:
    """``H ξ = b`` over ``n`` nodes, built from diagonal blocks and node-pair links."""

    n: int
    diag: F64 = field(init=False)
    rhs: F64 = field(init=False)
    _lo: list[I64] = field(default_factory=list, init=False)
    _hi: list[I64] = field(default_factory=list, init=False)
    _off: list[F64] = field(default_factory=list, init=False)

    def __post_init__(self) -> None:
        self.diag = np.zeros((self.n, 6, 6))
        self.rhs = np.zeros((self.n, 6))

    def add_links(self, lo: I64, hi: I64, info: F64, grad: F64) -> None:
        """Terms ``(r + J(ξ_lo − ξ_hi))`` with ``Σ wJᵀJ = info`` and ``Σ wJᵀr = grad``."""
        _accumulate(self.diag, lo, info)
        _accumulate(self.diag, hi, info)
        _accumulate(self.rhs, lo, -grad)
        _accumulate(self.rhs, hi, grad)
        self._lo.append(lo)
        self._hi.append(hi)
        self._off.append(-info)

    def add_unary(self, node: I64, info: F64, grad: F64) -> None:
        """Terms ``(r + J ξ_node)`` (a fixed partner, e.g. the ground plane or a prior)."""
        _accumulate(self.diag, node, info)
        _accumulate(self.rhs, node, -grad)

    def matrix(self) -> sp.bsr_matrix:
        """The matrix in 6 × 6 blocks (block-sparse rows: the fastest product for CG)."""
        lo = np.concatenate([*self._lo, np.zeros(0, np.int64)])
        hi = np.concatenate([*self._hi, np.zeros(0, np.int64)])
        off = np.concatenate([*self._off, np.zeros((0, 6, 6))])
        rows = np.concatenate([np.arange(self.n), lo, hi])
        cols = np.concatenate([np.arange(self.n), hi, lo])
        blocks = np.concatenate([self.diag, off, np.swapaxes(off, 1, 2)])
        order = np.lexsort((cols, rows))
        rows, cols, blocks = rows[order], cols[order], blocks[order]
        # merge duplicate (row, col) blocks
        key = rows * self.n + cols
        uniq, start = np.unique(key, return_index=True)
        if len(uniq) != len(key):
            blocks = np.add.reduceat(blocks, start, axis=0)
            rows, cols = uniq // self.n, uniq % self.n
        indptr = np.searchsorted(rows, np.arange(self.n + 1))
        return sp.bsr_matrix((blocks, cols, indptr), shape=(6 * self.n, 6 * self.n))

    def _band(self) -> F64:
        """Upper banded storage (12, 6n) of the block-tridiagonal part: the diagonal blocks and
        every block between consecutive nodes. Dropping the other off-diagonal blocks of a link
        ``[[M, −M], [−M, M]]`` leaves ``diag(M, M)``, so the band is positive definite too."""
        u = 11
        ab = np.zeros((u + 1, 6 * self.n))
        for i, j in zip(*_IU, strict=True):
            ab[u + i - j, 6 * np.arange(self.n) + j] = self.diag[:, i, j]
        lo = np.concatenate([*self._lo, np.zeros(0, np.int64)])
        hi = np.concatenate([*self._hi, np.zeros(0, np.int64)])
        off = np.concatenate([*self._off, np.zeros((0, 6, 6))])
        near = hi == lo + 1
        blocks = np.zeros((max(self.n - 1, 0), 6, 6))
        _accumulate(blocks, lo[near], off[near])
        for row in range(6):
            for col in range(6):
                ab[u - (6 + col - row), 6 * np.arange(1, self.n) + col] = blocks[:, row, col]
        return ab

    def solve(self, method: str = "pcg", *, rtol: float = 1e-6, maxiter: int = 1000) -> F64:
        """Twists (n, 6) solving the system.

        ``pcg`` (default): conjugate gradients preconditioned by the banded Cholesky factor of
        the block-tridiagonal part (chain + diagonal) — the links far apart in time are few
        per slice, so it converges in tens of iterations and costs O(n) memory. ``lu``: the
        sparse factorisation (SuperLU, symmetric mode, minimum-degree ordering, no pivoting):
        exact, but its fill-in grows quickly with the loop links (≈10 s for 15k unknowns)."""
        H = self.matrix()
        b = self.rhs.reshape(-1)
        if method == "lu":
            lu = splu(
                H.tocsc(),
                permc_spec="MMD_AT_PLUS_A",
                diag_pivot_thresh=0.0,
                options={"SymmetricMode": True},
            )
            return np.asarray(lu.solve(b), dtype=np.float64).reshape(self.n, 6)
        factor = cholesky_banded(self._band())
        pre = LinearOperator(
            H.shape, matvec=lambda v: cho_solve_banded((factor, False), v), dtype=np.float64
        )
        steps = 0

        def count(_: F64) -> None:
            nonlocal steps
            steps += 1

        x, info = cg(H, b, M=pre, rtol=rtol, maxiter=maxiter, callback=count)
        logger.debug("semi-rigid solve: %d unknowns, %d CG iterations", len(b), steps)
        if info != 0:
            logger.warning("semi-rigid solve: CG stopped after %d iterations unconverged", maxiter)
        return np.asarray(x, dtype=np.float64).reshape(self.n, 6)
