"""2D SDF-SLAM of the horizontal profiler: TSD grid, ray-cast model, RANSAC + ICP, loop closure.

    result = run_slam2d(scans, Slam2dParams(), initial_pose=profiler_start_pose(T_base_profiler))
    trajectory = base_trajectory(result.times, result.poses, T_base_profiler)

`run_slam2d` takes any iterable of `LaserScan` (no log reading inside); `tracker` holds the
per-scan steps (the front end), `submaps` the submaps and the pose graph (the back end),
`correlative` the branch-and-bound scan-to-map search the tracker falls back on when the
prediction is wrong (a slow sensor rate, a sharp turn, a lost track).

Whether a run failed is the result's: `Slam2dResult.verdict` is "" for a usable run, else
one line (more than ``max_unmatched_share`` of the scans unmatched, or the log ends lost);
`check_tracking` raises `Slam2dTrackingError` with it. `Slam2dResult.unmatched_stretches`
says where (scan range, times, held position).

Every stage works per beam or per grid cell on a few hundred to a few thousand of them, where
numpy's fixed cost per call is most of the time; those loops (TSD sampling, ray-casting,
integration, ICP association and normal equations, model normals, blob labels) are compiled
with numba (``@njit(cache=True)``: the first run compiles them, about 6 s, into
``__pycache__``), each beside the numpy-level function that calls it.
"""

from __future__ import annotations

from lasermap_cli.slam2d.odometry import ProfilerOdometry, profiler_odometry
from lasermap_cli.slam2d.result import Slam2dTrackingError, UnmatchedStretch, check_tracking
from lasermap_cli.slam2d.slam import LoopClosure, ScanStatus, Slam2dParams, Slam2dResult, run_slam2d
from lasermap_cli.slam2d.trajectory import base_trajectory, planar_poses, profiler_start_pose
from lasermap_cli.slam2d.tsd_grid import TsdGrid

__all__ = [
    "LoopClosure",
    "ProfilerOdometry",
    "ScanStatus",
    "Slam2dParams",
    "Slam2dResult",
    "Slam2dTrackingError",
    "TsdGrid",
    "UnmatchedStretch",
    "base_trajectory",
    "check_tracking",
    "planar_poses",
    "profiler_odometry",
    "profiler_start_pose",
    "run_slam2d",
]
