"""The odometry prior: a featureless corridor, where the scans cannot see the walk's progress."""

from __future__ import annotations

import math

import numpy as np

from lasermap_cli.io.records import OdometrySample
from lasermap_cli.slam2d import profiler_odometry, run_slam2d
from lasermap_cli.slam2d.posegraph import compose_pose, relative_pose
from tests.slam2d.walls import make_scans


def _corridor_walk() -> tuple[np.ndarray, np.ndarray]:
    """60 m of corridor 2.4 m wide (no end within range); the walker speeds up and slows down."""
    t = np.arange(0.0, 16.0, 1 / 25)
    speed = 1.0 + 0.6 * np.sin(2 * math.pi * t / 5.0)
    x = 5.0 + np.concatenate([[0.0], np.cumsum(speed[1:] * np.diff(t))])
    y = 1.2 + 0.1 * np.sin(2 * math.pi * t / 3.0)
    yaw = np.arctan2(np.gradient(y, t), np.gradient(x, t))
    return t, np.column_stack([x, y, yaw])


def _wheel_odometry(t: np.ndarray, truth: np.ndarray, seed: int = 1) -> list[OdometrySample]:
    """Odometry of the true path with 2 % scale error, noise and a slow heading drift."""
    rng = np.random.default_rng(seed)
    steps = relative_pose(truth[:-1], truth[1:])
    steps[:, :2] *= 1.02
    steps[:, :2] += rng.normal(0, 0.002, (len(steps), 2))
    steps[:, 2] += rng.normal(0, math.radians(0.05), len(steps)) + math.radians(0.01)
    pose = np.zeros(3)
    out = []
    for k, ti in enumerate(t):
        if k:
            pose = compose_pose(pose, steps[k - 1])
        q = np.array([0.0, 0.0, math.sin(pose[2] / 2), math.cos(pose[2] / 2)])
        out.append(
            OdometrySample(
                float(ti), "odom", "base_link", np.array([*pose[:2], 0.0]), q, np.zeros((6, 6))
            )
        )
    return out


def test_odometry_carries_the_pose_along_a_featureless_corridor() -> None:
    t, truth = _corridor_walk()
    walls = np.array([[-50.0, 0.0, 110.0, 0.0], [-50.0, 2.4, 110.0, 2.4]])
    scans = make_scans(walls, t, truth, max_range=20.0)
    odometry = profiler_odometry(_wheel_odometry(t, truth), np.eye(4))
    without = run_slam2d(scans, initial_pose=truth[0])
    with_odometry = run_slam2d(scans, initial_pose=truth[0], odometry=odometry)
    assert with_odometry.odometry_scans == len(scans) - 1 and without.odometry_scans == 0
    along = [float(np.abs(r.poses[:, 0] - truth[:, 0]).max()) for r in (without, with_odometry)]
    across = float(np.abs(with_odometry.poses[:, 1] - truth[:, 1]).max())
    walked = float(truth[-1, 0] - truth[0, 0])  # 16.3 m
    # constant velocity cannot follow the speed changes (metres off); with odometry the walk is
    # off by about the odometry's own 2 % scale error
    assert along[0] > 1.0, along
    assert along[1] < 0.025 * walked, along
    assert across < 0.03  # the walls still correct the sideways odometry noise


def test_odometry_samples_interpolate_and_report_gaps() -> None:
    times = np.array([0.0, 0.1, 0.2, 1.0])
    T = np.repeat(np.eye(4)[None], 4, axis=0)
    T[:, 0, 3] = [0.0, 0.1, 0.2, 1.0]
    T_bp = np.eye(4)
    T_bp[0, 3] = 0.5  # the profiler half a metre ahead of base_link
    odo = profiler_odometry((times, T), T_bp)
    assert np.allclose(odo.motion(0.0, 0.15), [0.15, 0.0, 0.0])
    assert np.allclose(odo.pose_at(0.0), [0.5, 0.0, 0.0])
    assert odo.motion(0.15, 0.5) is None  # 0.8 s between samples: no odometry there
    assert odo.motion(-1.0, 0.1) is None
    # unordered samples and a corrupt (NaN) one: sorted, and the bad one skipped
    T_bad = T.copy()
    T_bad[1, 0, 3] = np.nan
    odo = profiler_odometry((times[::-1], T_bad[::-1]), np.eye(4))
    assert np.array_equal(odo.times, [0.0, 0.2, 1.0])
    assert np.allclose(odo.motion(0.0, 0.1), [0.1, 0.0, 0.0])


def test_the_tf_chain_odom_to_base_link_is_used_when_there_is_no_odometry_topic() -> None:
    from lasermap_cli.io.records import TransformSample
    from lasermap_cli.io.sensors import resolve_odometry
    from lasermap_cli.io.tf import TransformBuffer

    samples = [
        TransformSample(
            t, "odom", "base_link", np.array([t, 0.0, 0.0]), np.array([0, 0, 0, 1.0]), False
        )
        for t in np.arange(0.0, 2.0, 0.05)
    ]

    class _Log:  # the two things resolve_odometry asks of a log without an Odometry topic
        def topics_of_type(self, msgtype: str) -> list[str]:
            return []

        def tf(self) -> TransformBuffer:
            return TransformBuffer(samples)

    found = resolve_odometry(_Log(), None, "base_link")  # type: ignore[arg-type]
    assert found is not None and found.source == "/tf odom → base_link"
    odometry = profiler_odometry((found.times, found.T_odom_body), found.T_body_base)
    assert np.allclose(odometry.motion(0.5, 1.0), [0.5, 0.0, 0.0])
