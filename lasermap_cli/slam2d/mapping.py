"""The output occupancy map of the profiler: hit/miss counts along the rays of the final poses.

Every valid return is a hit in its cell; the rays of every ``scan_stride``-th scan (sampled at
half the cell size up to one cell short of the return) are misses, weighted by the stride. A cell
is occupied when hits / (hits + misses) exceeds ``occupied_ratio``, free when it has misses and
the ratio is below ``free_ratio``, unknown otherwise (the usual counting model, Thrun et al.
"Probabilistic Robotics" §9.2 in its frequency form). No-return beams carve nothing: a dropout
must not punch a hole through a wall.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.io.records import LaserScan

__all__ = ["occupancy_counts", "occupancy_from_counts"]

F64 = NDArray[np.float64]


def _endpoints(scan: LaserScan, pose: F64, max_range: float) -> tuple[F64, F64]:
    ranges = np.asarray(scan.ranges, np.float64)
    ok = scan.valid & (ranges <= max_range)
    a = pose[2] + scan.angles[ok]
    r = ranges[ok]
    return r, a


def occupancy_counts(
    scans: Sequence[LaserScan],
    poses: F64,
    *,
    resolution: float,
    max_range: float = 30.0,
    scan_stride: int = 2,
    margin: float = 1.0,
) -> tuple[NDArray[np.float32], NDArray[np.float32], tuple[float, float]]:
    """Hits and (stride-weighted) misses per cell, rows = y, and the world xy of cell (0, 0)'s corner.

    ``poses`` are the profiler's (x, y, yaw) in the map frame, one per scan.
    """
    ends: list[F64] = []
    for scan, pose in zip(scans, poses, strict=True):
        r, a = _endpoints(scan, pose, max_range)
        ends.append(np.column_stack([pose[0] + r * np.cos(a), pose[1] + r * np.sin(a)]))
    allpts = np.concatenate([*ends, poses[:, :2]]) if ends else poses[:, :2]
    lo = np.floor((allpts.min(axis=0) - margin) / resolution) * resolution
    hi = allpts.max(axis=0) + margin
    w = math.ceil((hi[0] - lo[0]) / resolution) + 1
    h = math.ceil((hi[1] - lo[1]) / resolution) + 1
    hits = np.zeros(h * w, np.float64)
    misses = np.zeros(h * w, np.float64)

    def flat(xy: F64) -> NDArray[np.intp]:
        ij = np.floor((xy - lo) / resolution).astype(np.intp)
        return ij[:, 1] * w + ij[:, 0]

    for e in ends:
        if len(e):
            hits += np.bincount(flat(e), minlength=h * w)
    step = 0.5 * resolution
    batch_o: list[F64] = []
    batch_t: list[F64] = []
    batch_a: list[F64] = []
    pending = 0
    stride = max(1, scan_stride)
    for k in range(0, len(scans), stride):
        r, a = _endpoints(scans[k], poses[k], max_range)
        n_s = np.maximum(np.floor((r - resolution) / step).astype(np.int64), 0)
        total = int(n_s.sum())
        if total == 0:
            continue
        ray = np.repeat(np.arange(len(r)), n_s)
        start = np.concatenate([[0], np.cumsum(n_s)[:-1]])
        t = (np.arange(total) - start[ray] + 0.5) * step
        batch_o.append(np.repeat(poses[k : k + 1, :2], total, axis=0))
        batch_t.append(t)
        batch_a.append(a[ray])
        pending += total
        if pending > 2_000_000 or k + stride >= len(scans):
            o = np.concatenate(batch_o)
            t = np.concatenate(batch_t)
            aa = np.concatenate(batch_a)
            xy = o + t[:, None] * np.column_stack([np.cos(aa), np.sin(aa)])
            misses += np.bincount(flat(xy), minlength=h * w)
            batch_o, batch_t, batch_a, pending = [], [], [], 0
    if batch_o:
        o = np.concatenate(batch_o)
        t = np.concatenate(batch_t)
        aa = np.concatenate(batch_a)
        xy = o + t[:, None] * np.column_stack([np.cos(aa), np.sin(aa)])
        misses += np.bincount(flat(xy), minlength=h * w)
    # a cell is crossed by ~(cell / step) samples per ray: count rays, not samples
    misses *= stride * step / resolution
    return (
        hits.reshape(h, w).astype(np.float32),
        misses.reshape(h, w).astype(np.float32),
        (float(lo[0]), float(lo[1])),
    )


def occupancy_from_counts(
    hits: NDArray[np.float32],
    misses: NDArray[np.float32],
    *,
    occupied_ratio: float = 0.35,
    free_ratio: float = 0.1,
) -> NDArray[np.int8]:
    """int8 cells: 100 occupied, 0 free, −1 unknown (ROS ``nav_msgs/OccupancyGrid`` values)."""
    total = hits + misses
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(total > 0, hits / np.maximum(total, 1e-9), 0.0)
    out = np.full(hits.shape, -1, np.int8)
    out[(misses > 0) & (ratio < free_ratio)] = 0
    out[(hits >= 1) & (ratio > occupied_ratio)] = 100
    return out
