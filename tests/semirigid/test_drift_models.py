"""The injected-drift models of the refinement benchmarks (tests/semirigid/conftest.inject_drift):
the integrated one bends the path with its heading error, the independent one does not."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tests.semirigid.conftest import inject_drift


def _walk() -> np.ndarray:
    """Poses of a 40 s walk round an ellipse, heading along the direction of travel."""
    t = np.linspace(0.0, 40.0, 2000)
    poses = np.repeat(np.eye(4)[None], len(t), axis=0)
    poses[:, 0, 3], poses[:, 1, 3] = 8.0 * np.cos(t / 6.5), 4.0 * np.sin(t / 6.5)
    heading = np.arctan2(4.0 * np.cos(t / 6.5), -8.0 * np.sin(t / 6.5))
    poses[:, :3, :3] = Rotation.from_euler("z", heading[:, None]).as_matrix()
    return poses


def _crab_deg(poses: np.ndarray, reference: np.ndarray) -> float:
    """How far the angle between the heading and the direction of travel departs from the
    reference poses' (a sampled curve's chords are not its tangents), at most, deg."""

    def crab(p: np.ndarray) -> np.ndarray:
        step = np.diff(p[:, :2, 3], axis=0)
        heading = np.arctan2(p[:-1, 1, 0], p[:-1, 0, 0])
        return np.arctan2(step[:, 1], step[:, 0]) - heading

    return float(np.degrees(np.abs(np.angle(np.exp(1j * (crab(poses) - crab(reference)))))).max())


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_integrated_drift_bends_the_path_with_the_heading(seed: int) -> None:
    poses = _walk()
    independent = inject_drift(poses, seed=seed, lateral_m=0.0)
    integrated = inject_drift(poses, seed=seed, lateral_m=0.0, model="integrated")
    for drifted in (independent, integrated):
        turned = (
            Rotation.from_matrix(drifted[:, :3, :3]) * Rotation.from_matrix(poses[:, :3, :3]).inv()
        )
        assert np.degrees(np.abs(turned.as_rotvec()[:, 2])).max() == pytest.approx(2.0, abs=0.01)
    assert _crab_deg(integrated, poses) < 0.05
    assert _crab_deg(independent, poses) > 1.0  # heading turned, the path not: the rig crabs
    # the integrated error moves the positions too, by at most the stretch and the bend
    moved = np.linalg.norm(integrated[:, :2, 3] - poses[:, :2, 3], axis=1)
    assert 0.05 < moved.max() < 0.5 + np.radians(2.0) * 60.0


def test_unknown_drift_model_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown drift model"):
        inject_drift(_walk(), seed=1, model="sideways")
