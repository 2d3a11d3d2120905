from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lasermap_cli.errors import InputError
from lasermap_cli.geometry import Trajectory


def line_trajectory() -> Trajectory:
    times = np.array([10.0, 11.0, 12.0])
    rotations = Rotation.from_euler("z", [[0.0], [90.0], [180.0]], degrees=True)
    translations = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 1.0, 0]])
    return Trajectory(times, rotations, translations)


def test_interpolates_slerp_and_linear() -> None:
    rotations, translations = line_trajectory().interpolate([10.5, 11.25])
    np.testing.assert_allclose(translations, [[0.5, 0, 0], [1.0, 0.25, 0]], atol=1e-12)
    np.testing.assert_allclose(
        rotations.as_euler("xyz", degrees=True)[:, 2], [45.0, 112.5], atol=1e-9
    )


def test_keeps_float64_absolute_times() -> None:
    # NumPy 2 weak promotion: a float32 offset added to a python float stays float32.
    base = 1.7e9
    trajectory = Trajectory(
        base + np.array([0.0, 1.0]), Rotation.identity(2), np.array([[0.0, 0, 0], [1.0, 0, 0]])
    )
    offsets = np.array([0.25], dtype=np.float32)
    _, translations = trajectory.interpolate(base + offsets.astype(np.float64))
    np.testing.assert_allclose(translations[0, 0], 0.25, atol=1e-6)
    assert trajectory.times.dtype == np.float64


def test_outside_range_is_an_error_unless_clamped() -> None:
    trajectory = line_trajectory()
    with pytest.raises(InputError, match="outside the trajectory"):
        trajectory.interpolate([9.0])
    _, translations = trajectory.interpolate([9.0, 13.0], extrapolate=True)
    np.testing.assert_allclose(translations, [[0.0, 0, 0], [1.0, 1.0, 0]])


def test_rejects_unsorted_and_nan() -> None:
    with pytest.raises(InputError, match="strictly increasing"):
        Trajectory(np.array([1.0, 0.5]), Rotation.identity(2), np.zeros((2, 3)))
    with pytest.raises(InputError, match="NaN"):
        Trajectory(
            np.array([0.0, 1.0]), Rotation.identity(2), np.array([[0.0, 0, 0], [np.nan, 0, 0]])
        )


def test_single_pose_trajectory_interpolates_constant() -> None:
    trajectory = Trajectory(
        np.array([5.0]), Rotation.from_euler("z", [30.0], degrees=True), np.array([[1.0, 2.0, 3.0]])
    )
    rotations, translations = trajectory.interpolate([5.0, 5.0])
    assert len(rotations) == 2
    np.testing.assert_allclose(translations, [[1.0, 2.0, 3.0]] * 2)


def test_matrices_round_trip() -> None:
    trajectory = line_trajectory()
    again = Trajectory.from_matrices(trajectory.times, trajectory.matrices())
    np.testing.assert_allclose(again.translations, trajectory.translations)
    assert np.allclose(
        np.abs(np.sum(again.rotations.as_quat() * trajectory.rotations.as_quat(), axis=1)), 1.0
    )
