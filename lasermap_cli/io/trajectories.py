"""Trajectory files: TUM (``t x y z qx qy qz qw``) and KITTI (12 values of a 3×4 matrix per line)."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from lasermap_cli.errors import InputError
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.atomic import atomic_path

__all__ = ["read_tum", "write_kitti", "write_tum"]


def read_tum(path: str | os.PathLike[str]) -> Trajectory:
    """Read a TUM trajectory (comments with ``#`` allowed); quaternions are normalised."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"trajectory file not found: {path}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data": see below
            data = np.loadtxt(path, comments="#", dtype=np.float64, ndmin=2)
    except (ValueError, UnicodeDecodeError) as err:
        detail = " ".join(str(err).split())
        raise InputError(f"{path} is not a TUM trajectory (t x y z qx qy qz qw): {detail}") from err
    if data.size == 0:
        raise InputError(f"{path} holds no poses")
    if data.shape[1] != 8:
        raise InputError(
            f"{path} is not a TUM trajectory: expected 8 columns, found {data.shape[1]}"
        )
    quat = data[:, 4:8]
    with np.errstate(over="ignore"):  # components beyond 1e154: an infinite norm, refused
        norms = np.linalg.norm(quat, axis=1)
    if np.any(~np.isfinite(norms)) or np.any(norms < 1e-9):
        raise InputError(f"{path} has invalid quaternions")
    order = np.argsort(data[:, 0], kind="stable")
    if np.any(order != np.arange(len(order))):
        raise InputError(f"{path}: timestamps are not sorted")
    try:
        return Trajectory(data[:, 0], Rotation.from_quat(quat / norms[:, None]), data[:, 1:4])
    except InputError as err:  # NaN or repeated times: name the file
        raise InputError(f"{path}: {err}") from err


def write_tum(path: str | os.PathLike[str], trajectory: Trajectory) -> Path:
    """Write ``trajectory`` as TUM text, atomically (nanosecond time resolution)."""
    table = np.column_stack(
        [trajectory.times, trajectory.translations, trajectory.rotations.as_quat()]
    )
    with atomic_path(path) as tmp:
        np.savetxt(
            tmp, table, fmt=["%.9f"] + ["%.6f"] * 3 + ["%.9f"] * 4, header="t x y z qx qy qz qw"
        )
    return Path(path)


def write_kitti(path: str | os.PathLike[str], trajectory: Trajectory) -> Path:
    """Write ``trajectory`` in KITTI odometry format (row-major 3×4 per line, no times), atomically."""
    T = trajectory.matrices()
    with atomic_path(path) as tmp:
        np.savetxt(tmp, T[:, :3, :].reshape(len(T), 12), fmt="%.9e")
    return Path(path)
