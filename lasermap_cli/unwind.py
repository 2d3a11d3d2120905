"""Unwinding: every scanner point into the map frame at its own measurement time.

A point ``p`` measured at time ``t`` in the scanner frame goes to the map with

    x = T_map_base(t) · T_base_scanner · p                                   (rotating scanner)
    x = T_map_base(t) · T_base_tiltbase · Rot_axis(angle(t)) · T_axis_laser · p   (actuated lidar)

where ``T_map_base(t)`` is the trajectory interpolated with Slerp + linear translation
(`lasermap_cli.geometry.Trajectory`) and ``angle(t)`` the joint angle interpolated linearly.

Speed: the trajectory (composed with the fixed ``T_base_scanner``) is sampled once, exactly, at
its own poses and every ≤ 2 ms between them (`PoseGrid`); a point then takes a linear blend of
the two neighbouring grid poses. Over 2 ms the blend differs from Slerp by θ²/8 of the rotation
θ turned in that interval (≈ 2·10⁻⁶ rad at 2 rad/s, 0.1 mm at 50 m), far below the sensor
noise, and it costs a few array operations per point (no per-point `Rotation` objects).

Points outside the trajectory's time span are dropped (never extrapolated) and counted, like
the points removed by range gating and the carrier's blind sector (`Gating`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.cloud import Cloud
from lasermap_cli.errors import StageError
from lasermap_cli.geometry.gating import Gating, gate_mask
from lasermap_cli.geometry.se3 import rotate_about_axis
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.records import PointSlice
from lasermap_cli.io.sensors import JointMotion, JointTrack, ResolvedScanner

__all__ = [
    "Gating",
    "JointTrack",
    "PoseGrid",
    "UnwindStats",
    "gate_mask",
    "rotate_about_axis",
    "to_mount_frame",
    "unwind_points",
    "unwind_slices",
]

logger = logging.getLogger(__name__)

F64 = NDArray[np.float64]
ProgressCallback = Callable[[int], None]


@dataclass
class UnwindStats:
    """Counts accumulated while unwinding (mutable: pass one in, read it afterwards)."""

    slices: int = 0
    points_in: int = 0
    points_out: int = 0
    dropped_range: int = 0
    dropped_blind_sector: int = 0
    dropped_outside_trajectory: int = 0
    time_span: tuple[float, float] | None = None

    def as_dict(self) -> dict[str, object]:
        return {
            "slices": self.slices,
            "points_in": self.points_in,
            "points_out": self.points_out,
            "dropped_range": self.dropped_range,
            "dropped_blind_sector": self.dropped_blind_sector,
            "dropped_outside_trajectory": self.dropped_outside_trajectory,
        }


@dataclass(frozen=True)
class PoseGrid:
    """``T_map_base(t) · T_right`` sampled exactly at grid nodes, blended linearly between them.

    The nodes are the trajectory's own poses with every interval split evenly into steps of at
    most ``dt`` (so the grid follows the piecewise-Slerp trajectory through its knots).
    nodes: (K,) times; rows: (12, K) component-major poses (row-major 3×3 rotation, then the
    translation); deltas: (12, K-1) differences of consecutive poses; inv_length: (K-1,)
    1 / node spacing; a uniform bucket table (width ``bucket_width``: the last node at or before
    each bucket's start, and ``split``, the time of the node inside the bucket or +inf) finds a
    time's node in O(1).
    Build with `PoseGrid.from_trajectory`.
    """

    nodes: F64
    rows: F64
    deltas: F64
    inv_length: F64
    bucket_width: float
    buckets: NDArray[np.int64]
    split: F64
    min_spacing: float

    #: points per inner block of `transform` (keeps the temporaries in cache)
    block: ClassVar[int] = 16384

    @classmethod
    def from_trajectory(
        cls,
        trajectory: Trajectory,
        *,
        T_right: F64 | None = None,
        dt: float = 0.002,
    ) -> PoseGrid:
        """Sample ``trajectory`` (Slerp + linear) at its poses and every ≤ ``dt`` s between."""
        if not dt > 0:
            raise StageError(f"pose grid step must be positive, got {dt}")
        knots = trajectory.times
        if len(knots) == 1:
            nodes = knots.copy()
        else:
            gaps = np.diff(knots)
            parts = np.maximum(np.ceil(gaps / dt - 1e-9), 1).astype(np.int64)
            owner = np.repeat(np.arange(len(gaps)), parts)
            step = np.arange(len(owner)) - np.repeat(np.cumsum(parts) - parts, parts)
            nodes = np.append(knots[owner] + gaps[owner] * (step / parts[owner]), knots[-1])
        T = trajectory.interpolate_matrices(nodes, extrapolate=True)
        if T_right is not None:
            T = T @ np.asarray(T_right, dtype=np.float64)
        k = len(nodes)
        rows = np.concatenate([T[:, :3, :3].reshape(k, 9), T[:, :3, 3]], axis=1).T.copy()
        if k > 1:
            deltas = np.ascontiguousarray(np.diff(rows, axis=1))
            spacing = np.diff(nodes)
            inv_length = 1.0 / spacing
            span = float(nodes[-1] - nodes[0])
            # at most one node inside a bucket when the width is below the smallest spacing
            width = max(0.999 * float(spacing.min()), span / 5e7)
            edges = nodes[0] + width * np.arange(int(span / width) + 2)
            buckets = np.clip(np.searchsorted(nodes, edges, side="right") - 1, 0, k - 2)
            following = nodes[np.minimum(buckets + 1, k - 1)]
            split = np.where(following < edges + width, following, np.inf)
        else:
            deltas = np.zeros((12, 1))
            inv_length = np.zeros(1)
            width = 1.0
            buckets = np.zeros(1, dtype=np.int64)
            split = np.full(1, np.inf)
        min_spacing = float(np.diff(nodes).min()) if k > 1 else math.inf
        return cls(
            nodes, rows, deltas, inv_length, width, buckets.astype(np.int64), split, min_spacing
        )

    @property
    def start(self) -> float:
        return float(self.nodes[0])

    @property
    def end(self) -> float:
        return float(self.nodes[-1])

    def inside(self, times: F64) -> NDArray[np.bool_]:
        """True for times within the grid's (the trajectory's) span."""
        times = np.asarray(times)
        return (times >= self.nodes[0]) & (times <= self.nodes[-1])

    def _locate(self, times: F64) -> tuple[NDArray[np.int64], F64]:
        t = np.asarray(times, dtype=np.float64)
        if len(self.nodes) == 1:
            return np.zeros(len(t), dtype=np.int64), np.zeros(len(t))
        b = ((t - self.nodes[0]) * (1.0 / self.bucket_width)).astype(np.int64)
        np.clip(b, 0, len(self.buckets) - 1, out=b)
        k = self.buckets.take(b)
        k += t >= self.split.take(b)
        last = len(self.nodes) - 2
        np.minimum(k, last, out=k)
        while self.bucket_width >= self.min_spacing:  # buckets holding several nodes (huge spans)
            ahead = (k < last) & (self.nodes.take(k + 1) <= t)
            if not ahead.any():
                break
            k += ahead
        frac = (t - self.nodes.take(k)) * self.inv_length.take(k)
        np.clip(frac, 0.0, 1.0, out=frac)
        return k, frac

    def blended_rows(self, times: F64) -> F64:
        """(N, 12) blended poses at ``times`` (inside the span; outside they are clamped)."""
        return self.blended_components(times).T

    def blended_components(self, times: F64) -> F64:
        """(12, N) component-major blended poses at ``times`` (see ``rows``)."""
        k, frac = self._locate(times)
        out = np.empty((12, len(k)))
        for j in range(12):
            out[j] = self.rows[j].take(k)
            out[j] += frac * self.deltas[j].take(k)
        return out

    def rotations_translations(self, times: F64) -> tuple[F64, F64]:
        """(N, 3, 3) rotations (blended, not re-orthonormalised) and (N, 3) translations."""
        m = self.blended_rows(times)
        return m[:, :9].reshape(-1, 3, 3), np.ascontiguousarray(m[:, 9:12])

    def transform(self, times: F64, xyz: F64) -> F64:
        """Points ``xyz`` (right frame) at ``times`` into the map: (N, 3) float64.

        Evaluated per component in cache-sized blocks (≈ 20 M points/s on one core).
        """
        times = np.asarray(times, dtype=np.float64)
        xyz = np.asarray(xyz)
        out = np.empty((len(times), 3))
        rows, deltas = self.rows, self.deltas
        for a in range(0, len(times), self.block):
            b = min(a + self.block, len(times))
            k, frac = self._locate(times[a:b])
            p = xyz[a:b]
            for r in range(3):
                acc = rows[9 + r].take(k) + frac * deltas[9 + r].take(k)
                for c in range(3):
                    j = 3 * r + c
                    acc += (rows[j].take(k) + frac * deltas[j].take(k)) * p[:, c]
                out[a:b, r] = acc
        return out


def _as_grid(trajectory: Trajectory | PoseGrid, T_right: F64 | None, grid_dt: float) -> PoseGrid:
    if isinstance(trajectory, PoseGrid):
        if T_right is not None:
            raise StageError("pass T_base_scanner when building the PoseGrid, not both")
        return trajectory
    return PoseGrid.from_trajectory(trajectory, T_right=T_right, dt=grid_dt)


def unwind_points(
    xyz_scanner: F64,
    times: F64,
    slice_index: NDArray[np.int64],
    trajectory: Trajectory | PoseGrid,
    T_base_scanner: F64 | None,
    *,
    intensity: NDArray[np.float32] | None = None,
    beam_index: NDArray[np.int32] | None = None,
    gating: Gating | None = None,
    time_offset: float = 0.0,
    grid_dt: float = 0.002,
    stats: UnwindStats | None = None,
) -> Cloud:
    """Unwind scanner-frame points (absolute float64 ``times``) into the map frame.

    ``x = T_map_base(t + time_offset) · T_base_scanner · p``. With a prepared `PoseGrid`
    (already composed with ``T_base_scanner``) pass ``T_base_scanner=None``. Points failing
    ``gating`` or outside the trajectory's span are dropped and counted in ``stats``.
    Returned ``time`` is the corrected log time ``t + time_offset`` (float64).
    """
    grid = _as_grid(trajectory, T_base_scanner, grid_dt)
    xyz_scanner = np.asarray(xyz_scanner)
    n = len(xyz_scanner)
    # float64 before adding: with NumPy 2 a python float + float32 array stays float32.
    t = np.asarray(times, dtype=np.float64) + np.float64(time_offset)
    keep = np.ones(n, dtype=bool)
    dropped_range = dropped_blind = 0
    if gating is not None:
        keep, dropped_range, dropped_blind = gate_mask(xyz_scanner, gating)
    inside = grid.inside(t)
    dropped_time = int(np.count_nonzero(keep & ~inside))
    keep &= inside
    if stats is not None:
        stats.points_in += n
        stats.dropped_range += dropped_range
        stats.dropped_blind_sector += dropped_blind
        stats.dropped_outside_trajectory += dropped_time
    all_kept = bool(keep.all())
    sel = slice(None) if all_kept else np.flatnonzero(keep)
    t_kept = t[sel]
    xyz_map = grid.transform(t_kept, xyz_scanner[sel])
    cloud = Cloud(
        xyz_map,
        t_kept,
        (
            np.zeros(len(t_kept), np.float32)
            if intensity is None
            else np.asarray(intensity, dtype=np.float32)[sel]
        ),
        np.asarray(slice_index, dtype=np.int64)[sel],
        (
            np.zeros(len(t_kept), np.int32)
            if beam_index is None
            else np.asarray(beam_index, dtype=np.int32)[sel]
        ),
    )
    if stats is not None:
        stats.points_out += len(cloud)
        if len(cloud):
            lo, hi = float(t_kept.min()), float(t_kept.max())
            if stats.time_span is not None:
                lo, hi = min(lo, stats.time_span[0]), max(hi, stats.time_span[1])
            stats.time_span = (lo, hi)
    return cloud


def _concat_slices(
    batch: list[PointSlice], first_index: int
) -> tuple[F64, F64, NDArray[np.int64], NDArray[np.float32], NDArray[np.int32]]:
    counts = np.fromiter((len(s) for s in batch), dtype=np.int64, count=len(batch))
    xyz = np.concatenate([s.xyz for s in batch])
    times = np.concatenate([np.asarray(s.time, dtype=np.float64) for s in batch])
    intensity = np.concatenate([s.intensity for s in batch])
    ring = np.concatenate([s.ring for s in batch])
    slice_index = np.repeat(np.arange(first_index, first_index + len(batch)), counts)
    return xyz, times, slice_index, intensity, ring


def unwind_slices(
    slices: Iterable[PointSlice],
    trajectory: Trajectory | PoseGrid,
    T_base_scanner: F64 | None,
    *,
    gating: Gating | None = None,
    time_offset: float = 0.0,
    batch_points: int = 1_000_000,
    grid_dt: float = 0.002,
    first_slice_index: int = 0,
    stats: UnwindStats | None = None,
    progress: ProgressCallback | None = None,
) -> Iterator[Cloud]:
    """Stream scanner slices into map-frame clouds of about ``batch_points`` points each.

    Slices are numbered in arrival order from ``first_slice_index`` (``Cloud.slice_index``);
    ``Cloud.beam_index`` is the slice's ring/point index. Memory stays bounded by one batch.
    ``progress`` is called with the number of slices consumed.
    """
    grid = _as_grid(trajectory, T_base_scanner, grid_dt)
    batch: list[PointSlice] = []
    pending = 0
    index = first_slice_index

    def flush() -> Cloud:
        nonlocal index, pending
        xyz, times, slice_index, intensity, ring = _concat_slices(batch, index)
        index += len(batch)
        done = len(batch)
        batch.clear()
        pending = 0
        cloud = unwind_points(
            xyz,
            times,
            slice_index,
            grid,
            None,
            intensity=intensity,
            beam_index=ring,
            gating=gating,
            time_offset=time_offset,
            stats=stats,
        )
        if stats is not None:
            stats.slices += done
        if progress is not None:
            progress(done)
        return cloud

    for s in slices:
        batch.append(s)
        pending += len(s)
        if pending >= batch_points:
            yield flush()
    if batch:
        yield flush()


# --------------------------------------------------------------------------- actuated lidar


def to_mount_frame(
    scanner: ResolvedScanner, xyz_sensor: F64, times: F64
) -> tuple[F64, NDArray[np.bool_]]:
    """Sensor-frame points into the mount frame, and which of them the motion covers.

    A PointCloud2 scanner's frame is its mount: the points as they are, all covered. An
    actuated lidar's point goes through the motor at its time, ``M(t) · T_moving_laser · p``
    (Rodrigues about the joint axis, or the tf link interpolated); points outside the motion's
    samples are marked uncovered (their mount-frame position is then meaningless).
    """
    if scanner.motion is None:
        return xyz_sensor, np.ones(len(xyz_sensor), dtype=bool)
    motion = scanner.motion
    t = np.asarray(times, dtype=np.float64)
    inside = (t >= motion.start) & (t <= motion.end)
    T = np.eye(4) if scanner.T_moving_laser is None else scanner.T_moving_laser
    p_moving = np.asarray(xyz_sensor, np.float64) @ T[:3, :3].T + T[:3, 3]
    if isinstance(motion, JointMotion):
        return rotate_about_axis(p_moving, np.asarray(motion.axis), motion.track.at(t)), inside
    out = np.empty_like(p_moving)
    block = 65536  # (block, 4, 4) interpolated transforms at a time
    for a in range(0, len(t), block):
        M = motion.matrices(t[a : a + block])
        out[a : a + block] = np.einsum("nij,nj->ni", M[:, :3, :3], p_moving[a : a + block])
        out[a : a + block] += M[:, :3, 3]
    return out, inside
