"""2D SDF-SLAM of the horizontal profiler: TSD-grid tracking, RANSAC + ICP, submaps, loop closure.

`run_slam2d` is the whole method in a few lines: a `Tracker` (the front end: predict, register,
check, accept, integrate; `lasermap_cli.slam2d.tracker`) takes the scans one by one and inserts
the matched ones into overlapping submaps; a `SubmapGraph` (the back end;
`lasermap_cli.slam2d.submaps`) turns finished submaps into pose-graph nodes, closes loops
between them and, at the end, moves every scan by its submap's correction.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.io.records import LaserScan
from lasermap_cli.slam2d.odometry import ProfilerOdometry
from lasermap_cli.slam2d.params import Slam2dParams
from lasermap_cli.slam2d.result import LoopClosure, ScanStatus, Slam2dResult
from lasermap_cli.slam2d.tracker import Tracker

__all__ = ["LoopClosure", "ScanStatus", "Slam2dParams", "Slam2dResult", "run_slam2d"]

F64 = NDArray[np.float64]


def run_slam2d(
    scans: Iterable[LaserScan],
    params: Slam2dParams | None = None,
    *,
    initial_pose: F64 | None = None,
    odometry: ProfilerOdometry | None = None,
    progress: Callable[[int], None] | None = None,
) -> Slam2dResult:
    """Track the profiler through ``scans`` (time-ordered) and close loops.

    ``initial_pose`` is the profiler's (x, y, yaw) at the first scan in the map frame (default 0).
    With ``odometry`` the prediction between two scans is its relative motion where it covers
    both (constant velocity elsewhere).
    Returns the profiler poses at each scan's mid time; scans of an unusable geometry (no valid
    return, a failed match) are reported in ``status`` and get the constant-velocity prediction.
    """
    tracker = Tracker(params or Slam2dParams(), initial_pose, odometry)
    for k, scan in enumerate(scans):
        tracker.track(k, scan)
        if progress is not None:
            progress(1)
    return tracker.result()
