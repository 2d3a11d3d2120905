"""The block-sparse normal equations over pose twists and how they are solved.

Each term is quadratic in twists ``ξ`` (6 per node). A *link* between nodes ``a < b`` whose
residuals depend on ``ξ_a − ξ_b`` with information ``M`` and gradient ``g`` adds ``M`` to the
diagonal blocks, ``−M`` to the two off-diagonal ones and ``∓g`` to the right-hand side (the LUM
system of Borrmann et al. 2008, eq. (7)–(9); the semi-rigid system of Elseberg et al. 2013 has the
same shape with one node per slice). A point between two slices moves with a blend of their
twists (`Blend`), so its terms reach up to four nodes (`NormalEquations.add_blended_terms`). With
the gauge fixed the matrix is symmetric positive definite: block-tridiagonal (the slice chain)
plus the links between slices far apart in time.

Priors over runs of consecutive nodes (`NormalEquations.add_stencil_terms`: the gait prior's
finite differences over four slices) add blocks up to three nodes apart (``bands``).

Solver: conjugate gradients preconditioned by the *banded Cholesky* factor (bandwidth 11, or
23 with four-node stencils) of the block-banded part, both compiled (`banded`: LAPACK's banded
factor through OpenBLAS was ≈20× slower for its threads' waiting). scipy has no sparse Cholesky (scikit-sparse/CHOLMOD ships only a source
package needing SuiteSparse headers), and
SuperLU in symmetric mode (kept as ``method="lu"``) suffers fill-in from the many links: ≈10 s per
solve at 15k unknowns, far too slow for the 116k of the paper-sized survey, while the
preconditioned CG needs O(n) memory and about 50 products with the block-sparse (BSR) matrix
per solve, ≈50 ms each there (≈1.4 M blocks with the blended terms; BSR is a quarter faster than
CSR).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from numba import njit, prange
from numpy.typing import NDArray
from scipy.sparse.linalg import splu

from lasermap_cli.semirigid.banded import banded_cholesky, pcg

__all__ = ["Blend", "LinkTerms", "NormalEquations", "point_jacobians"]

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


def _accumulate(target: F64, index: I64, values: F64) -> None:
    """``target[index] += values`` with repeated indices, in index order (np.add.at is slow; the
    sparse scatter product this replaced built a (len(target), m) matrix per call, a tenth of
    the paper survey's refine)."""
    if len(index) == 0:
        return
    if not target.flags.c_contiguous:
        raise ValueError("_accumulate needs a C-contiguous target (it adds through a view)")
    m = len(index)
    _scatter_add(
        target.reshape(len(target), -1),
        np.ascontiguousarray(index, np.int64),
        np.ascontiguousarray(values, np.float64).reshape(m, -1),
    )


@njit(cache=True)
def _scatter_add(target: F64, index: I64, values: F64) -> None:
    for k in range(len(index)):
        row = index[k]
        for c in range(values.shape[1]):
            target[row, c] += values[k, c]


# for each entry of a 6 × 6 block, its index among the upper-triangle entries
_FROM_UPPER = np.zeros((6, 6), np.intp)
_FROM_UPPER[_IU] = np.arange(len(_IU[0]))
_FROM_UPPER[_IU[1], _IU[0]] = np.arange(len(_IU[0]))


def _symmetric(upper: F64) -> F64:
    """(L, 6, 6) symmetric blocks from their (L, 21) upper-triangle entries."""
    return np.take(upper, _FROM_UPPER.ravel(), axis=1).reshape(-1, 6, 6)


@njit(cache=True, parallel=True)
def _group_blocks(indptr: I64, members: I64, coefficient: F64, J: F64, w: F64) -> F64:
    """Per group ``Σ coefficient · w · JᵀJ`` over its points (``members[indptr[g]:indptr[g+1]]``),
    the 21 upper-triangle entries: the products formed per point on the fly, groups in
    parallel (a sparse product over a stored (P, 21) array read 336 MB per slot pair on the
    paper survey and was an eighth of its refine)."""
    out = np.zeros((len(indptr) - 1, 21))
    for g in prange(len(indptr) - 1):
        for k in range(indptr[g], indptr[g + 1]):
            p = members[k]
            cw = coefficient[p] * w[p]
            e = 0
            for i in range(6):
                ji = cw * J[p, i]
                for j in range(i, 6):
                    out[g, e] += ji * J[p, j]
                    e += 1
    return out


@njit(cache=True, parallel=True)
def _group_gradients(indptr: I64, members: I64, coefficient: F64, J: F64, wr: F64) -> F64:
    """Per group ``Σ coefficient · w r0 · J`` over its points: (groups, 6)."""
    out = np.zeros((len(indptr) - 1, 6))
    for g in prange(len(indptr) - 1):
        for k in range(indptr[g], indptr[g + 1]):
            p = members[k]
            c = coefficient[p] * wr[p]
            for i in range(6):
                out[g, i] += c * J[p, i]
    return out


@dataclass(frozen=True)
class Blend:
    """One side of a point term, per point: the twist ``(1 − α) ξ_lo + α ξ_lo+1`` of the two
    nodes around the point's time, or ``ξ_lo`` alone (``alpha`` None)."""

    lo: I64
    alpha: F64 | None = None


@dataclass
class NormalEquations:
    """``H ξ = b`` over ``n`` nodes: diagonal blocks, blocks between consecutive nodes (the
    slice chain: ``next[i]`` is block (i, i+1)), blocks of stencil terms ``k ≥ 2`` nodes
    apart (``bands[k][i]`` is block (i, i+k)) and the other off-diagonal blocks (links
    between nodes far apart in time, one block per node pair and call)."""

    n: int
    chain: int | None = None  # nodes 0…chain−1 form the slice chain (default: all)
    diag: F64 = field(init=False)
    next: F64 = field(init=False)
    rhs: F64 = field(init=False)
    bands: dict[int, F64] = field(default_factory=dict, init=False)  # blocks (i, i+k), k ≥ 2
    _lo: list[I64] = field(default_factory=list, init=False)
    _hi: list[I64] = field(default_factory=list, init=False)
    _off: list[F64] = field(default_factory=list, init=False)

    def __post_init__(self) -> None:
        self.diag = np.zeros((self.n, 6, 6))
        self.next = np.zeros((max(self.n - 1, 0), 6, 6))
        self.rhs = np.zeros((self.n, 6))

    def _add_off(self, lo: I64, hi: I64, blocks: F64) -> None:
        """Off-diagonal blocks (lo, hi), lo < hi (their transposes at (hi, lo))."""
        near = hi == lo + 1
        _accumulate(self.next, lo[near], blocks[near])
        self._lo.append(lo[~near])
        self._hi.append(hi[~near])
        self._off.append(blocks[~near])

    def add_links(self, lo: I64, hi: I64, info: F64, grad: F64) -> None:
        """Terms ``(r + J(ξ_lo − ξ_hi))`` with ``Σ wJᵀJ = info`` and ``Σ wJᵀr = grad``."""
        _accumulate(self.diag, lo, info)
        _accumulate(self.diag, hi, info)
        _accumulate(self.rhs, lo, -grad)
        _accumulate(self.rhs, hi, grad)
        self._add_off(lo, hi, -info)

    def add_blended_terms(self, a: Blend, b: Blend, J: F64, r0: F64, w: F64) -> None:
        """Point terms ``w (r0 + J(ξ_a − ξ_b))²`` where a side's twist may blend two nodes
        (`Blend`: a point between two slices, by its own time).

        A point's (up to four) slots are its nodes with coefficients ``c``: ``(1 − α, α)`` on
        side a, ``(−(1 − β), −β)`` on side b (one node with ``±1`` for an unblended side). Every
        pair of slots adds ``c_u c_v w JᵀJ`` to its block and every slot ``−c_u w Jᵀr0`` to its
        node's right-hand side. The points of one node pair (``a.lo``, ``b.lo``) share their
        slots' nodes, so each of these sums is one compiled pass over the groups' points
        (`_group_blocks`, `_group_gradients`)."""
        P = len(r0)
        if P == 0:
            return
        uniq, inv = np.unique(a.lo * self.n + b.lo, return_inverse=True)
        members = np.argsort(inv, kind="stable")  # the points of each group, in point order
        indptr = np.zeros(len(uniq) + 1, np.int64)
        np.cumsum(np.bincount(inv, minlength=len(uniq)), out=indptr[1:])
        J = np.ascontiguousarray(J, np.float64)
        w = np.ascontiguousarray(w, np.float64)

        # slots: (node per group, coefficient per point)
        slots: list[tuple[I64, F64]] = []
        for nodes, sign, alpha in ((uniq // self.n, 1.0, a.alpha), (uniq % self.n, -1.0, b.alpha)):
            if alpha is None:
                slots.append((nodes, np.full(P, sign)))
            else:
                slots += [(nodes, sign * (1.0 - alpha)), (nodes + 1, sign * alpha)]
        wr = np.ascontiguousarray(w * r0)
        for node, c in slots:
            _accumulate(self.rhs, node, -_group_gradients(indptr, members, c, J, wr))
        # blocks: on the diagonal, between consecutive nodes, or far apart (merged per pair)
        far_keys: list[I64] = []
        far_blocks: list[F64] = []
        diag = np.zeros((self.n, len(_IU[0])))  # upper-triangle entries, symmetrised at the end
        chain = np.zeros((len(self.next), len(_IU[0])))
        for u, (nu, cu) in enumerate(slots):
            for v in range(u, len(slots)):
                nv, cv = slots[v]
                upper = _group_blocks(indptr, members, cu * cv, J, w)  # (groups, 21)
                if u == v:
                    _accumulate(diag, nu, upper)
                    continue
                lo, hi = np.minimum(nu, nv), np.maximum(nu, nv)
                same, near = lo == hi, hi == lo + 1
                _accumulate(diag, lo[same], 2.0 * upper[same])  # blocks (a, b) and (b, a)
                _accumulate(chain, lo[near], upper[near])
                far = ~(same | near)
                far_keys.append(lo[far] * self.n + hi[far])
                far_blocks.append(upper[far])
        self.diag += _symmetric(diag)
        self.next += _symmetric(chain)
        keys = np.concatenate(far_keys)
        uniq, rows = np.unique(keys, return_inverse=True)
        gather = sp.csr_matrix(
            (np.ones(len(keys)), (rows, np.arange(len(keys)))), shape=(len(uniq), len(keys))
        )
        self._lo.append(uniq // self.n)
        self._hi.append(uniq % self.n)
        self._off.append(_symmetric(np.asarray(gather @ np.concatenate(far_blocks))))

    def add_stencil_terms(self, first: I64, J: F64, r: F64, w: F64) -> None:
        """Scalar terms ``w (r + Σ_j J_j ξ_{first+j})²`` over runs of consecutive nodes
        (a finite-difference prior): ``J`` (K, m, 6) per term and slot, ``r`` and ``w`` (K,)."""
        m = J.shape[1]
        for u in range(m):
            g = (w * r)[:, None] * J[:, u]
            _accumulate(self.rhs, first + u, -g)
            for v in range(u, m):
                block = w[:, None, None] * J[:, u, :, None] * J[:, v, None, :]
                k = v - u
                if k == 0:
                    _accumulate(self.diag, first + u, block)
                elif k == 1:
                    _accumulate(self.next, first + u, block)
                else:
                    band = self.bands.setdefault(k, np.zeros((self.n - k, 6, 6)))
                    _accumulate(band, first + u, block)

    def add_unary(self, node: I64, info: F64, grad: F64) -> None:
        """Terms ``(r + J ξ_node)`` (a fixed partner, e.g. the ground plane or a prior)."""
        _accumulate(self.diag, node, info)
        _accumulate(self.rhs, node, -grad)

    def matrix(self) -> sp.bsr_matrix:
        """The matrix in 6 × 6 blocks (block-sparse rows: the fastest product for CG).

        The blocks off the chain (links, stencil bands) are merged per node pair first, so that
        every (row, column) is one block; each block is then written once into its place in
        row order (no concatenated copy of all blocks, no second copy in sorted order)."""
        n = self.n
        lo = [*self._lo, *(np.arange(n - k) for k in self.bands)]
        hi = [*self._hi, *(np.arange(k, n) for k in self.bands)]
        far_lo = np.concatenate([*lo, np.zeros(0, np.int64)]).astype(np.int64)
        far_hi = np.concatenate([*hi, np.zeros(0, np.int64)]).astype(np.int64)
        off = np.concatenate([*self._off, *self.bands.values(), np.zeros((0, 6, 6))])
        key = far_lo * n + far_hi
        uniq, inverse = np.unique(key, return_inverse=True)
        if len(uniq) < len(key):  # the same pair from several calls, or a link on a band
            merged = np.zeros((len(uniq), 6, 6))
            _accumulate(merged, inverse.astype(np.int64), off)
            off, far_lo, far_hi = merged, uniq // n, uniq % n
        chain = np.arange(len(self.next))
        diagonal = np.arange(n)
        parts = [
            (diagonal, diagonal, self.diag, False),
            (chain, chain + 1, self.next, False),
            (chain + 1, chain, self.next, True),
            (far_lo, far_hi, off, False),
            (far_hi, far_lo, off, True),
        ]
        rows = np.concatenate([r for r, _, _, _ in parts])
        cols = np.concatenate([c for _, c, _, _ in parts])
        order = np.argsort(rows * n + cols)
        place = np.empty_like(order)
        place[order] = np.arange(len(order))
        data = np.empty((len(order), 6, 6))
        start = 0
        for r, _, blocks, transposed in parts:
            end = start + len(r)
            data[place[start:end]] = np.swapaxes(blocks, 1, 2) if transposed else blocks
            start = end
        indptr = np.searchsorted(rows[order], np.arange(n + 1))
        return sp.bsr_matrix((data, cols[order], indptr), shape=(6 * n, 6 * n))

    def _band(self) -> F64:
        """Upper banded storage (6w, 6n) of the block-banded part, w blocks wide: the diagonal
        blocks, every block between consecutive chain nodes, and the stencil terms' blocks
        (``bands``, kept whole). Dropping the other off-diagonal blocks of a link ``[[M, −M], [−M, M]]``
        leaves ``diag(M, M)``, and of a blended term between slices far apart its two sides'
        principal blocks, so the band is positive definite too."""
        width = 1 + max(self.bands, default=1)  # blocks per band row
        u = 6 * width - 1
        ab = np.zeros((u + 1, 6 * self.n))
        for i, j in zip(*_IU, strict=True):
            ab[u + i - j, 6 * np.arange(self.n) + j] = self.diag[:, i, j]
        blocks = self.next.copy()
        if self.chain is not None:  # nodes after the chain (e.g. the floor) stay off the band
            blocks[max(self.chain - 1, 0) :] = 0.0
        for row in range(6):
            for col in range(6):
                ab[u - (6 + col - row), 6 * np.arange(1, self.n) + col] = blocks[:, row, col]
        for k, band in self.bands.items():
            for row in range(6):
                for col in range(6):
                    ab[u - (6 * k + col - row), 6 * np.arange(k, self.n) + col] = band[:, row, col]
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
        # the banded factor, H · p and the dot products compiled (`banded`: OpenBLAS's threads
        # made LAPACK's banded Cholesky ≈20× slower on this 2-core machine)
        factor = banded_cholesky(self._band())
        x, steps, converged = pcg(H, b, factor, rtol=rtol, maxiter=maxiter)
        logger.debug("semi-rigid solve: %d unknowns, %d CG iterations", len(b), steps)
        if not converged:
            logger.warning("semi-rigid solve: CG stopped after %d iterations unconverged", maxiter)
        return np.asarray(x, dtype=np.float64).reshape(self.n, 6)
