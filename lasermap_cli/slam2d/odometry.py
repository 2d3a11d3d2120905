"""An optional odometry prior for the tracker: the profiler's motion between two scans.

Robots often log wheel odometry (``nav_msgs/Odometry``, or the ``/tf`` chain odom → base_link).
Between two scans the tracker then predicts with the odometry's relative motion instead of
constant velocity. The prediction is still only a prior of ICP (``motion_sigma_*``): the scan
corrects odometry's slip and scale error where it observes the motion, and along a direction it
cannot observe (a featureless corridor) the odometry carries the pose where constant velocity
would only extrapolate.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from lasermap_cli.geometry.se3 import from_rotation_translation
from lasermap_cli.io.records import OdometrySample
from lasermap_cli.slam2d.posegraph import compose_pose, relative_pose
from lasermap_cli.slam2d.trajectory import planar_poses, profiler_start_pose

__all__ = ["ProfilerOdometry", "profiler_odometry"]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class ProfilerOdometry:
    """Planar poses (x, y, yaw) of the profiler in the odometry frame at increasing ``times``."""

    times: F64
    poses: F64
    max_gap: float = 0.5  # s: across a longer gap between samples there is no odometry

    def pose_at(self, t: float) -> F64 | None:
        """The interpolated pose at ``t``, None outside the samples or inside a gap."""
        times = self.times
        if len(times) < 2 or t < times[0] or t > times[-1]:
            return None
        i = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2))
        dt = times[i + 1] - times[i]
        if dt > self.max_gap:
            return None
        f = (t - times[i]) / dt if dt > 0 else 0.0
        step = relative_pose(self.poses[i], self.poses[i + 1])
        return compose_pose(self.poses[i], f * step)

    def motion(self, t0: float, t1: float) -> F64 | None:
        """The profiler's motion from ``t0`` to ``t1`` in its frame at ``t0`` (None: unknown)."""
        a = self.pose_at(t0)
        b = self.pose_at(t1)
        if a is None or b is None:
            return None
        return relative_pose(a, b)


def profiler_odometry(
    samples: Iterable[OdometrySample] | tuple[F64, F64],
    T_base_profiler: F64,
    *,
    max_gap: float = 0.5,
) -> ProfilerOdometry:
    """`ProfilerOdometry` from ``nav_msgs/Odometry`` samples of base_link, or from
    ``(times, T_odom_base)`` ((N,), (N, 4, 4)) such as a tf lookup; ``T_base_profiler`` moves
    them to the profiler (planar part only, like the tracked poses)."""
    if isinstance(samples, tuple):
        times = np.asarray(samples[0], np.float64)
        base = planar_poses(np.asarray(samples[1], np.float64))
    else:
        rows = list(samples)
        times = np.array([s.stamp for s in rows], np.float64)
        base = np.zeros((0, 3))
        if rows:
            rotation = Rotation.from_quat(np.array([s.rotation_xyzw for s in rows]))
            T = from_rotation_translation(rotation, np.array([s.translation for s in rows]))
            base = planar_poses(T)
    # time order, one sample per stamp, no non-finite poses (a corrupt message is skipped)
    order = np.argsort(times, kind="stable")
    times, base = times[order], base[order]
    keep = np.all(np.isfinite(base), axis=1) & np.isfinite(times)
    times, base = times[keep], base[keep]
    unique = np.concatenate([[True], np.diff(times) > 0]) if len(times) else np.zeros(0, bool)
    times, base = times[unique], base[unique]
    prof = compose_pose(base, np.broadcast_to(profiler_start_pose(T_base_profiler), base.shape))
    return ProfilerOdometry(times, np.asarray(prof, np.float64), max_gap)
