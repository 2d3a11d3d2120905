"""The closed-form 3 × 3 eigen-decomposition against LAPACK's."""

import numpy as np
import pytest

from lasermap_cli.geometry.eigen3 import symmetric3_eigen


def _entries(m: np.ndarray) -> tuple[np.ndarray, ...]:
    return m[:, 0, 0], m[:, 1, 1], m[:, 2, 2], m[:, 0, 1], m[:, 0, 2], m[:, 1, 2]


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_matches_eigh_on_patches_lines_and_blobs(dtype: type) -> None:
    """Flat patches, lines, blobs in random orientations; float32 input is computed in float64."""
    rng = np.random.default_rng(0)
    spread = np.array([[1.0, 0.5, 0.01], [1.0, 0.02, 0.01], [1.0, 1.0, 1.0], [0.3, 0.2, 0.1]])
    pts = rng.standard_normal((4000, 12, 3)) * spread[np.arange(4000) % 4, None, :]
    rot = np.linalg.qr(rng.standard_normal((4000, 3, 3)))[0]
    pts = np.einsum("nij,nkj->nki", rot, pts)
    pts -= pts.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", pts, pts)
    cov = cov.astype(dtype)
    values, vector = symmetric3_eigen(*_entries(cov))
    ref_values, ref_vectors = np.linalg.eigh(cov.astype(np.float64))
    tol = 1e-10
    assert np.all(np.abs(values - ref_values) <= tol * ref_values[:, 2:])
    assert np.allclose(np.linalg.norm(vector, axis=1), 1.0, atol=1e-5)
    # the smallest eigenvector is defined where λ₃ is well separated from λ₂
    simple = (ref_values[:, 1] - ref_values[:, 0]) > 0.01 * ref_values[:, 2]
    cos = np.abs(np.einsum("ij,ij->i", vector[simple], ref_vectors[simple, :, 0]))
    assert simple.sum() > 2000 and cos.min() > np.cos(np.radians(0.1))


def test_zero_and_isotropic_matrices_give_a_unit_vector() -> None:
    cov = np.stack([np.zeros((3, 3)), 2.0 * np.eye(3)])
    values, vector = symmetric3_eigen(*_entries(cov))
    assert np.allclose(values, [[0, 0, 0], [2, 2, 2]])
    assert np.allclose(np.linalg.norm(vector, axis=1), 1.0)
