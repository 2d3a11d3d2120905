"""What `run_slam2d` returns: per-scan poses and status, the submaps and the loop closures."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["LoopClosure", "ScanStatus", "Slam2dResult"]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class ScanStatus:
    """What happened to one scan."""

    time: float  # mid time of the scan (log time, s)
    matched: bool
    reason: str  # "" when matched; else why not (no returns, low inlier ratio, …)
    inlier_ratio: float
    rms: float
    degenerate: int
    submap: int
    # smallest eigenvalue of the registration's translational JᵀJ: about how many returns
    # constrain the least observed direction (a corridor's axis); NaN when not registered
    weakest_returns: float = float("nan")


@dataclass(frozen=True)
class LoopClosure:
    """An accepted loop edge: ``relative`` = T_old_new (x, y, yaw) between submaps ``old`` and
    ``new``, with the inlier vote that accepted it."""

    old: int
    new: int
    relative: F64
    inlier_ratio: float
    inliers: int


@dataclass
class Slam2dResult:
    """Per-scan sensor poses (x, y, yaw) of the profiler in the map frame, and what happened."""

    times: F64
    poses: F64  # after loop closure
    poses_odometry: F64  # as tracked, before loop closure
    status: list[ScanStatus]
    loops: list[LoopClosure]
    submap_poses: F64
    submap_poses_odometry: F64
    loop_candidates: int = 0
    ransac_runs: int = 0
    stationary_scans: int = 0
    odometry_scans: int = 0  # scans predicted with the odometry prior
