"""The gait prior: the step frequency from the input trajectory, the oscillator terms, the
stencil terms of the normal equations and their banded preconditioner."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lasermap_cli.semirigid.gait import GaitPrior, estimate_step_frequency, gait_strength
from lasermap_cli.semirigid.linear import NormalEquations

RATE = 50.0  # slices per second


def _walk(
    duration: float = 40.0, step_hz: float = 1.8, sway: float = 1.0, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Node times, rotations and positions of a carrier walking a circle of 8 m radius at
    1.2 m/s, its heading wobbling by 1.5° and its path swaying by 1.5 cm at the stride
    frequency (both scaled by ``sway``), with a little white noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 1.0 / RATE)
    angle = 1.2 * t / 8.0
    stride = np.pi * step_hz * t
    heading = angle + np.pi / 2 + sway * np.radians(1.5) * np.sin(stride + 1.1)
    heading += rng.normal(0.0, np.radians(0.05), len(t))
    radius = 8.0 + sway * 0.015 * np.sin(stride)
    xy = radius[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
    xy += rng.normal(0.0, 0.002, xy.shape)
    R0 = Rotation.from_euler("z", heading[:, None]).as_matrix()
    return t, R0, np.column_stack([xy, np.zeros(len(t))])


def test_step_frequency_from_the_sway_of_the_input_trajectory() -> None:
    t, R0, t0 = _walk(step_hz=1.8)
    assert estimate_step_frequency(t, R0, t0) == pytest.approx(1.8, abs=0.02)
    t, R0, t0 = _walk(step_hz=2.1, seed=1)
    assert estimate_step_frequency(t, R0, t0) == pytest.approx(2.1, abs=0.02)


def test_no_gait_without_a_sway_or_on_a_short_survey() -> None:
    t, R0, t0 = _walk(sway=0.0)  # a trolley: only noise
    assert estimate_step_frequency(t, R0, t0) is None
    t, R0, t0 = _walk(duration=8.0)  # fewer than ten strides
    assert estimate_step_frequency(t, R0, t0) is None


def test_gait_strength_is_the_speed_over_the_cruising_speed() -> None:
    t = np.arange(0.0, 30.0, 1.0 / RATE)
    x = np.where(t < 10.0, 0.0, 1.2 * (t - 10.0))  # stands 10 s, then walks
    strength = gait_strength(t, np.column_stack([x, np.zeros((len(t), 2))]))
    assert np.all(strength[t < 8.0] < 0.01)
    np.testing.assert_allclose(strength[t > 12.0], 1.0, atol=0.01)


def _residual_norm(R: np.ndarray, t: np.ndarray, R0: np.ndarray, t0: np.ndarray, times) -> float:
    """‖rhs‖ of the gait terms alone: zero where the corrections are a free motion."""
    eq = NormalEquations(len(times))
    GaitPrior.build(times, R0, t0, 1.8, sigma_tilt=0.5, sigma_height=0.3).add_terms(eq, R, t)
    return float(np.linalg.norm(eq.rhs))


def test_a_sway_nod_lean_and_bob_at_the_gait_frequencies_cost_nothing() -> None:
    times, R0, t0 = _walk(step_hz=1.8, sway=0.0)
    heading = Rotation.from_matrix(R0).as_euler("xyz")[:, 2]
    step = 2 * np.pi * 1.8 * times

    def corrections(step_factor: float) -> tuple[np.ndarray, np.ndarray]:
        """Body roll at the stride, pitch (with a lean) and height at the step frequency,
        all at ``step_factor`` times the prior's step frequency, as map-frame corrections."""
        s = step * step_factor
        roll = np.radians(1.5) * np.sin(0.5 * s + 0.3)
        pitch = np.radians(0.8) + np.radians(1.0) * np.sin(s + 0.8)
        body = Rotation.from_euler("xyz", np.column_stack([roll, pitch, np.zeros_like(s)]))
        yaw = Rotation.from_euler("z", heading[:, None])
        R = (yaw * body * yaw.inv()).as_matrix()
        t = np.zeros((len(s), 3))
        t[:, 2] = 0.0125 * np.cos(s)
        t -= np.einsum("nij,nj->ni", R, t0) - t0  # the rig moves by the height only
        return R, t

    free = _residual_norm(*corrections(1.0), R0, t0, times)
    detuned = _residual_norm(*corrections(1.3), R0, t0, times)
    assert free < 0.02 * detuned


def test_stencil_terms_match_the_dense_normal_equations() -> None:
    rng = np.random.default_rng(2)
    n, K, m = 12, 20, 4
    first = rng.integers(0, n - m + 1, K)
    J = rng.normal(size=(K, m, 6))
    r, w = rng.normal(size=K), rng.uniform(0.5, 2.0, K)
    eq = NormalEquations(n)
    eq.add_stencil_terms(first, J, r, w)
    H, b = np.zeros((6 * n, 6 * n)), np.zeros(6 * n)
    for k in range(K):
        row = np.zeros(6 * n)
        for j in range(m):
            row[6 * (first[k] + j) : 6 * (first[k] + j + 1)] = J[k, j]
        H += w[k] * np.outer(row, row)
        b -= w[k] * r[k] * row
    np.testing.assert_allclose(eq.matrix().toarray(), H, atol=1e-10)
    np.testing.assert_allclose(eq.rhs.reshape(-1), b, atol=1e-10)


def test_the_banded_preconditioner_holds_the_stencils() -> None:
    """With four-node stencils the band is seven blocks wide, so the preconditioned CG solve
    agrees with the exact factorisation."""
    rng = np.random.default_rng(3)
    n = 80
    eq = NormalEquations(n)
    first = np.arange(n - 3, dtype=np.int64)
    J = rng.normal(size=(n - 3, 4, 6))
    eq.add_stencil_terms(first, J, rng.normal(size=n - 3), np.ones(n - 3))
    lo = np.arange(n - 1, dtype=np.int64)
    eq.add_links(lo, lo + 1, np.repeat(np.eye(6)[None], n - 1, axis=0), np.zeros((n - 1, 6)))
    eq.add_unary(np.zeros(1, np.int64), np.eye(6)[None] * 1e6, np.zeros((1, 6)))
    # the band holds the whole matrix here (chain and stencils only), in upper banded storage
    H = eq.matrix().toarray()
    band = eq._band()
    u = band.shape[0] - 1
    assert u == 23
    for k in range(u + 1):
        np.testing.assert_allclose(band[u - k, k:], np.diagonal(H, offset=k), atol=1e-9)
    np.testing.assert_allclose(eq.solve("pcg", rtol=1e-12), eq.solve("lu"), atol=1e-7)
