"""The sensor's motion between and during scans: velocity, de-skewing, zero-velocity detection."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["deskew", "stationary", "velocity_between"]

F64 = NDArray[np.float64]


def velocity_between(a: tuple[float, F64], b: tuple[float, F64]) -> F64:
    """Mean (vx, vy, ω) from (time, pose) ``a`` to ``b``, translation in ``b``'s sensor frame."""
    dt = b[0] - a[0]
    d = (b[1][:2] - a[1][:2]) / dt
    c, s = math.cos(b[1][2]), math.sin(b[1][2])
    w = math.remainder(b[1][2] - a[1][2], 2 * math.pi) / dt
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], w])


def deskew(pts: F64, dt: F64, vel: F64) -> F64:
    """Move points measured ``dt`` s from the scan's mid time into the mid-time sensor frame.

    ``vel`` = (vx, vy, ω) of the sensor in its own frame (first order in ``dt``).
    """
    a = vel[2] * dt
    c, s = np.cos(a), np.sin(a)
    x = c * pts[:, 0] - s * pts[:, 1] + vel[0] * dt
    y = s * pts[:, 0] + c * pts[:, 1] + vel[1] * dt
    return np.column_stack([x, y])


def stationary(
    previous: F64 | None, ranges: F64, valid: NDArray[np.bool_], threshold: float
) -> bool:
    """True when the 90th percentile of the range change of the beams valid in both scans is
    below ``threshold`` — zero-velocity detection. For range noise σ a static scene gives
    ≈ 2.3σ; walking 5 cm per scan moves the beams ahead by more (people and dropouts are
    under 10 %)."""
    if previous is None or threshold <= 0 or len(previous) != len(ranges):
        return False
    both = valid & np.isfinite(previous)
    if both.sum() < 0.5 * max(valid.sum(), 1):
        return False
    return bool(np.percentile(np.abs(ranges[both] - previous[both]), 90) < threshold)
