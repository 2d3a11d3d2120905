"""Wheel odometry of the carrier: its planar path, integrated from noisy increments.

Each increment of base_link's planar motion between two messages gets the scale error of a wrong
wheel radius and random-walk noise growing with the distance travelled (σ per √m, as wheel
slip), then the increments are chained in the ``odom`` frame, which starts at the first pose.
So odometry is locally smooth and good, and drifts without bound, as real wheel odometry does.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.records import OdometrySample

__all__ = ["wheel_odometry"]

F64 = NDArray[np.float64]


def wheel_odometry(
    trajectory: Trajectory,
    rate: float,
    *,
    scale_error: float,
    noise: float,
    yaw_noise: float,
    rng: np.random.Generator,
) -> list[OdometrySample]:
    """``nav_msgs/Odometry``-like samples of base_link in ``odom`` at ``rate`` Hz
    (``yaw_noise`` in rad per √m)."""
    times = np.arange(trajectory.start, trajectory.end, 1.0 / rate)
    if len(times) < 2:
        return []
    T = trajectory.interpolate_matrices(times)
    x, y = T[:, 0, 3], T[:, 1, 3]
    yaw = np.arctan2(T[:, 1, 0], T[:, 0, 0])
    # increments in the base frame of the earlier sample
    dx, dy = np.diff(x), np.diff(y)
    c, s = np.cos(yaw[:-1]), np.sin(yaw[:-1])
    fwd = (c * dx + s * dy) * (1 + scale_error)
    side = (-s * dx + c * dy) * (1 + scale_error)
    turn = np.mod(np.diff(yaw) + math.pi, 2 * math.pi) - math.pi
    root = np.sqrt(np.hypot(fwd, side))
    fwd = fwd + rng.normal(0.0, 1.0, len(fwd)) * noise * root
    side = side + rng.normal(0.0, 1.0, len(side)) * noise * root
    turn = turn + rng.normal(0.0, 1.0, len(turn)) * yaw_noise * root
    # chained in the odom frame (first pose = origin)
    heading = np.concatenate([[0.0], np.cumsum(turn)])
    ch, sh = np.cos(heading[:-1]), np.sin(heading[:-1])
    ox = np.concatenate([[0.0], np.cumsum(ch * fwd - sh * side)])
    oy = np.concatenate([[0.0], np.cumsum(sh * fwd + ch * side)])
    cov = np.zeros((6, 6))
    cov[0, 0] = cov[1, 1] = noise**2
    cov[5, 5] = yaw_noise**2
    return [
        OdometrySample(
            stamp=float(t),
            frame_id="odom",
            child_frame="base_link",
            translation=np.array([px, py, 0.0]),
            rotation_xyzw=np.array([0.0, 0.0, math.sin(h / 2), math.cos(h / 2)]),
            covariance=cov,
        )
        for t, px, py, h in zip(times, ox, oy, heading, strict=True)
    ]
