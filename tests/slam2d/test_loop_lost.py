"""Loop verification of a submap whose pose is known only roughly (begun after a lost track)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lasermap_cli.slam2d.loopclosure import (
    match_submaps,
    match_submaps_lost,
    point_map,
    voxel_downsample,
)
from lasermap_cli.slam2d.posegraph import relative_pose
from tests.slam2d.walls import cast, room_walls


def _submap_cloud(poses: list[np.ndarray], frame: np.ndarray, seed: int) -> np.ndarray:
    """The returns of 360° scans from ``poses`` (world), in the frame of pose ``frame``, with
    1 cm range noise, voxelised as a finished submap is."""
    rng = np.random.default_rng(seed)
    walls = room_walls()
    angles = np.radians(np.arange(0.0, 360.0, 0.5))
    pts = []
    for pose in poses:
        r = cast(walls, pose[:2], pose[2] + angles, 20.0)
        ok = np.isfinite(r)
        r = r[ok] + rng.normal(0.0, 0.01, ok.sum())
        a = pose[2] + angles[ok]
        pts.append(pose[:2] + r[:, None] * np.column_stack([np.cos(a), np.sin(a)]))
    world = np.concatenate(pts)
    c, s = math.cos(frame[2]), math.sin(frame[2])
    local = (world - frame[:2]) @ np.array([[c, -s], [s, c]])
    return voxel_downsample(local, 0.05)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_lost_stretch_is_found_again_from_any_heading_within_its_window(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    old_frame = np.array([3.0, 2.0, 0.3])
    old = point_map(_submap_cloud([old_frame, np.array([4.0, 2.5, 0.5])], old_frame, seed))
    # the new submap was begun from a held pose: its true heading is far from the held one
    true_new = np.array([3.6 + rng.uniform(-0.3, 0.3), 2.4, 0.3 + rng.uniform(1.0, 2.5)])
    new = _submap_cloud([true_new, true_new + np.array([0.5, 0.3, 0.1])], true_new, seed + 7)
    truth = relative_pose(old_frame, true_new)
    held = np.array([truth[0] + 0.2, truth[1] - 0.2, 0.0])  # the heading of the held pose
    gates = dict(min_inlier_ratio=0.7, min_inliers=100, inlier_distance=0.1)

    from_held = match_submaps(old, new, held, **gates)
    found = match_submaps_lost(old, new, held, (0.5, math.pi), **gates)

    err = found.relative - truth
    assert not (
        from_held.accepted
        and abs(math.remainder(from_held.relative[2] - truth[2], math.tau)) < math.radians(1)
    ), "the test's heading error must lie outside the registration's own basin"
    assert found.accepted
    assert np.hypot(err[0], err[1]) < 0.03
    assert abs(math.remainder(err[2], math.tau)) < math.radians(0.5)


def test_a_known_pose_is_the_plain_match() -> None:
    frame = np.array([3.0, 2.0, 0.3])
    old = point_map(_submap_cloud([frame], frame, 0))
    new = _submap_cloud([frame + np.array([0.2, 0.1, 0.05])], frame + np.array([0.2, 0.1, 0.05]), 1)
    guess = np.array([0.15, 0.05, 0.0])
    gates = dict(min_inlier_ratio=0.7, min_inliers=100, inlier_distance=0.1)
    plain = match_submaps(old, new, guess, **gates)
    same = match_submaps_lost(old, new, guess, (0.0, 0.0), **gates)
    assert plain.accepted and same.accepted
    np.testing.assert_array_equal(same.relative, plain.relative)
