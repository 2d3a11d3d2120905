"""The compiled banded Cholesky, its solves and the PCG against scipy's LAPACK and direct solve."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.linalg import cho_solve_banded, cholesky_banded

from lasermap_cli.semirigid.banded import (
    NotPositiveDefinite,
    banded_cholesky,
    banded_solve,
    pcg,
)


def _band(n: int, u: int, seed: int = 0) -> np.ndarray:
    """A diagonally dominant (so positive definite) symmetric band in LAPACK upper storage."""
    rng = np.random.default_rng(seed)
    ab = rng.normal(size=(u + 1, n))
    ab[u] = 2.0 * (u + 1) + rng.random(n)
    return ab


@pytest.mark.parametrize(("n", "u"), [(1, 0), (5, 11), (300, 11), (600, 23)])
def test_factor_and_solve_match_lapack(n: int, u: int) -> None:
    ab = _band(n, u)
    factor = banded_cholesky(ab)
    reference = cholesky_banded(ab)
    np.testing.assert_allclose(factor.T, reference, rtol=1e-12, atol=1e-12)
    b = np.random.default_rng(1).normal(size=n)
    np.testing.assert_allclose(
        banded_solve(factor, b), cho_solve_banded((reference, False), b), rtol=1e-10, atol=1e-12
    )


def test_not_positive_definite_is_refused() -> None:
    ab = _band(50, 5)
    ab[5, 20] = -1.0
    with pytest.raises(NotPositiveDefinite, match="pivot 20"):
        banded_cholesky(ab)


def test_pcg_solves_a_banded_plus_links_system() -> None:
    n, u = 240, 11
    ab = _band(n, u, seed=2)
    dense = np.zeros((n, n))
    for d in range(u + 1):
        idx = np.arange(d, n)
        dense[idx - d, idx] = ab[u - d, d:]
        dense[idx, idx - d] = ab[u - d, d:]
    links = np.zeros((n, n))
    links[3, 200] = links[200, 3] = 0.5  # a term far off the band
    H = sp.bsr_matrix(dense + links, blocksize=(6, 6))
    b = np.random.default_rng(3).normal(size=n)
    x, steps, converged = pcg(H, b, banded_cholesky(ab), rtol=1e-10, maxiter=200)
    assert converged and 0 < steps < 50
    np.testing.assert_allclose(x, np.linalg.solve(dense + links, b), rtol=1e-8, atol=1e-10)
    assert pcg(H, np.zeros(n), banded_cholesky(ab), rtol=1e-6, maxiter=5) == (
        pytest.approx(np.zeros(n)),
        0,
        True,
    )


def test_the_compiled_block_product_is_scipys() -> None:
    from lasermap_cli.semirigid.banded import _bsr_matvec

    rng = np.random.default_rng(5)
    dense = sp.random(120, 120, density=0.08, random_state=6).toarray()
    H = sp.bsr_matrix(dense + dense.T, blocksize=(6, 6))
    x = rng.normal(size=120)
    np.testing.assert_allclose(_bsr_matvec(H.indptr, H.indices, H.data, x), H @ x, rtol=1e-12)
