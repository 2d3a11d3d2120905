"""From planar profiler poses to the base_link trajectory (and back, for the start pose)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from lasermap_cli.geometry.se3 import invert
from lasermap_cli.geometry.trajectory import Trajectory

__all__ = ["base_trajectory", "planar_poses", "profiler_start_pose"]

F64 = NDArray[np.float64]


def _yaw(R: F64) -> F64:
    """Heading of the rotated x axis projected on the xy plane."""
    return np.arctan2(R[..., 1, 0], R[..., 0, 0])


def profiler_start_pose(T_base_profiler: F64) -> F64:
    """(x, y, yaw) of the profiler in the map when base_link starts at the map origin."""
    T = np.asarray(T_base_profiler, np.float64)
    return np.array([T[0, 3], T[1, 3], float(_yaw(T[:3, :3]))])


def planar_poses(T: F64) -> F64:
    """(N, 3) x, y, yaw of (N, 4, 4) transforms (roll, pitch and z dropped)."""
    return np.column_stack([T[:, 0, 3], T[:, 1, 3], _yaw(T[:, :3, :3])])


def base_trajectory(
    times: F64, profiler_poses: F64, T_base_profiler: F64, *, z: float = 0.0
) -> Trajectory:
    """``T_map_base = T_map_profiler · T_base_profiler⁻¹``, planarised (z, roll = pitch = 0).

    ``profiler_poses`` are the planar (x, y, yaw) of the profiler in the map; its scan plane is
    taken as horizontal, so the extrinsic's own roll/pitch do not tilt base_link.
    """
    n = len(times)
    c, s = np.cos(profiler_poses[:, 2]), np.sin(profiler_poses[:, 2])
    T_map_prof = np.zeros((n, 4, 4))
    T_map_prof[:, 0, 0] = c
    T_map_prof[:, 0, 1] = -s
    T_map_prof[:, 1, 0] = s
    T_map_prof[:, 1, 1] = c
    T_map_prof[:, 2, 2] = 1.0
    T_map_prof[:, 3, 3] = 1.0
    T_map_prof[:, 0, 3] = profiler_poses[:, 0]
    T_map_prof[:, 1, 3] = profiler_poses[:, 1]
    # the profiler's scan plane is the horizontal plane: level the extrinsic first
    T_bp = np.asarray(T_base_profiler, np.float64).copy()
    yaw_bp = float(_yaw(T_bp[:3, :3]))
    T_bp[:3, :3] = Rotation.from_euler("z", yaw_bp).as_matrix()
    T_map_base = T_map_prof @ invert(T_bp)
    xyyaw = planar_poses(T_map_base)
    translations = np.column_stack([xyyaw[:, :2], np.full(n, z)])
    rotations = Rotation.from_euler("z", xyyaw[:, 2:3])
    return Trajectory(np.asarray(times, np.float64), rotations, translations)
