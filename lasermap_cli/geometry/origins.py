"""Where the sensor was when each point was measured: its position from the trajectory."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.errors import InputError
from lasermap_cli.geometry.trajectory import Trajectory

__all__ = ["sensor_origins"]

F64 = NDArray[np.float64]


def sensor_origins(
    times: F64,
    trajectory: Trajectory,
    T_base_sensor: F64,
    *,
    step: float = 0.005,
    max_outside: float = 0.01,
) -> F64:
    """(N, 3) sensor position (map frame) at every point time (log time, s).

    Poses are interpolated once per ``step`` s bin (5 ms: under 1 cm at a walk), not per point.
    `InputError` when more than ``max_outside`` of the times lie over 50 ms outside the
    trajectory (a cloud whose times are not the log's, or another survey's trajectory); the
    rest are clamped to its ends.
    """
    times = np.asarray(times, np.float64).reshape(-1)
    if len(times) == 0:
        return np.zeros((0, 3))
    outside = (times < trajectory.start - 0.05) | (times > trajectory.end + 0.05)
    if outside.mean() > max_outside:
        raise InputError(
            f"{int(outside.sum())} of {len(times)} point times lie outside the trajectory "
            f"[{trajectory.start:.3f}, {trajectory.end:.3f}] s: pass the survey's trajectory "
            "or a cloud with log times"
        )
    t0 = float(times.min())
    key = np.floor((times - t0) / step).astype(np.int64)
    uniq, inverse = np.unique(key, return_inverse=True)
    T = trajectory.interpolate_matrices(t0 + (uniq + 0.5) * step, extrapolate=True)
    origins = (T @ np.asarray(T_base_sensor, np.float64))[:, :3, 3]
    return np.asarray(origins[inverse.reshape(-1)], np.float64)
