from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lasermap_cli.geometry import (
    compose,
    from_rotation_translation,
    invert,
    rotation_to_rpy_deg,
    rpy_deg_to_rotation,
    to_rotation_translation,
    transform_points,
)


def random_transforms(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return from_rotation_translation(Rotation.random(n, random_state=seed), rng.normal(size=(n, 3)))


def test_invert_gives_identity() -> None:
    T = random_transforms(5)
    np.testing.assert_allclose(T @ invert(T), np.broadcast_to(np.eye(4), T.shape), atol=1e-12)
    np.testing.assert_allclose(invert(T[0]) @ T[0], np.eye(4), atol=1e-12)


def test_compose_and_transform_points_agree() -> None:
    T_a_b, T_b_c = random_transforms(2, seed=3)
    points_c = np.random.default_rng(1).normal(size=(10, 3))
    points_a = transform_points(T_a_b, transform_points(T_b_c, points_c))
    np.testing.assert_allclose(
        transform_points(compose(T_a_b, T_b_c), points_c), points_a, atol=1e-12
    )


def test_rotation_translation_round_trip() -> None:
    T = random_transforms(4, seed=7)
    rotation, translation = to_rotation_translation(T)
    np.testing.assert_allclose(from_rotation_translation(rotation, translation), T, atol=1e-12)


def test_rpy_is_extrinsic_xyz_degrees() -> None:
    yaw_90 = rpy_deg_to_rotation([0.0, 0.0, 90.0])
    np.testing.assert_allclose(yaw_90.apply([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], atol=1e-12)
    rpy = np.array([1.5, -2.0, 30.0])
    np.testing.assert_allclose(rotation_to_rpy_deg(rpy_deg_to_rotation(rpy)), rpy, atol=1e-9)


@pytest.mark.parametrize("bad", [[1.0, 2.0], [[1.0, 2.0, 3.0]] * 2])
def test_rpy_rejects_wrong_shapes(bad: list) -> None:
    with pytest.raises(ValueError):
        rpy_deg_to_rotation(bad).as_matrix().reshape(3, 3)
