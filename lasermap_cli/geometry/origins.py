"""Where the sensor was when each point was measured: its position from the trajectory."""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from lasermap_cli.errors import InputError
from lasermap_cli.geometry.hashgrid import dense_unique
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
    if int(key.max()) < 50_000_000:  # the bins in linear time (np.unique sorts every point)
        uniq, inverse, _, _ = dense_unique(key, int(key.max()) + 1)
    else:
        uniq, inverse = np.unique(key, return_inverse=True)
    T = trajectory.interpolate_matrices(t0 + (uniq + 0.5) * step, extrapolate=True)
    origins = (T @ np.asarray(T_base_sensor, np.float64))[:, :3, 3]
    return _rows(np.ascontiguousarray(origins, np.float64), inverse.reshape(-1).astype(np.int64))


@njit(cache=True, parallel=True)
def _rows(table: F64, index: NDArray[np.int64]) -> F64:
    """``table[index]`` for a (M, 3) table: numpy's row gather took 0.7 s for 14.5 M points."""
    out = np.empty((len(index), 3))
    for k in prange(len(index)):
        i = index[k]
        out[k, 0] = table[i, 0]
        out[k, 1] = table[i, 1]
        out[k, 2] = table[i, 2]
    return out
