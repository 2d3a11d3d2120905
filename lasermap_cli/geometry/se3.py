"""Rigid transforms as 4×4 float64 arrays (``T_target_source``), scipy `Rotation` underneath.

Names carry frames: ``T_map_base @ T_base_scanner`` is ``T_map_scanner``, and
``transform_points(T_map_scanner, points_scanner)`` gives ``points_map``.
Roll/pitch/yaw are extrinsic x-y-z angles in degrees (REP 103).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

__all__ = [
    "axis_rotation_matrices",
    "compose",
    "from_rotation_translation",
    "invert",
    "rotate_about_axis",
    "rotation_to_rpy_deg",
    "rpy_deg_to_rotation",
    "to_rotation_translation",
    "transform_points",
]

F64 = NDArray[np.float64]


def from_rotation_translation(rotation: Rotation, translation: ArrayLike) -> F64:
    """4×4 transform(s) from a rotation (single or stacked) and translation(s) in metres."""
    t = np.asarray(translation, dtype=np.float64)
    matrix = rotation.as_matrix()
    if matrix.ndim == 2:
        T = np.eye(4)
        T[:3, :3] = matrix
        T[:3, 3] = t
        return T
    T = np.zeros((matrix.shape[0], 4, 4))
    T[:, :3, :3] = matrix
    T[:, :3, 3] = t
    T[:, 3, 3] = 1.0
    return T


def to_rotation_translation(T: F64) -> tuple[Rotation, F64]:
    """Split 4×4 transform(s) into a `Rotation` and translation(s)."""
    T = np.asarray(T, dtype=np.float64)
    return Rotation.from_matrix(T[..., :3, :3]), T[..., :3, 3].copy()


def invert(T: F64) -> F64:
    """Inverse of rigid transform(s) ``T_a_b`` → ``T_b_a``, without a general matrix inverse."""
    T = np.asarray(T, dtype=np.float64)
    R_t = np.swapaxes(T[..., :3, :3], -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = R_t
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", R_t, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def compose(*transforms: F64) -> F64:
    """Product ``T_0 @ T_1 @ …`` of (broadcastable) transforms."""
    out = np.asarray(transforms[0], dtype=np.float64)
    for T in transforms[1:]:
        out = out @ T
    return out


def transform_points(T: F64, points: ArrayLike) -> F64:
    """Apply one 4×4 transform to (N, 3) points."""
    p = np.asarray(points, dtype=np.float64)
    return p @ T[:3, :3].T + T[:3, 3]


def rpy_deg_to_rotation(rpy_deg: ArrayLike) -> Rotation:
    """Rotation from roll, pitch, yaw in degrees (extrinsic x, y, z)."""
    return Rotation.from_euler("xyz", np.asarray(rpy_deg, dtype=np.float64), degrees=True)


def rotation_to_rpy_deg(rotation: Rotation) -> F64:
    """Roll, pitch, yaw in degrees (extrinsic x, y, z) of a rotation."""
    return np.asarray(rotation.as_euler("xyz", degrees=True), dtype=np.float64)


def rotate_about_axis(points: F64, axis: ArrayLike, angles: F64) -> F64:
    """Rodrigues: rotate each point (N, 3) about the unit ``axis`` by its own angle (rad)."""
    k = np.asarray(axis, dtype=np.float64)
    k = k / np.linalg.norm(k)
    c = np.cos(angles)[:, None]
    s = np.sin(angles)[:, None]
    kxp = np.cross(k, points)
    kdp = (points @ k)[:, None]
    out: F64 = points * c + kxp * s + k[None, :] * kdp * (1.0 - c)
    return out


def axis_rotation_matrices(axis: ArrayLike, angles: ArrayLike) -> F64:
    """(N, 4, 4) rotations about the unit ``axis`` (through the origin) by ``angles`` (rad)."""
    a = np.asarray(angles, dtype=np.float64).reshape(-1)
    k = np.asarray(axis, dtype=np.float64)
    k = k / np.linalg.norm(k)
    T = np.zeros((len(a), 4, 4))
    T[:, :3, :3] = Rotation.from_rotvec(a[:, None] * k[None, :]).as_matrix()
    T[:, 3, 3] = 1.0
    return T
