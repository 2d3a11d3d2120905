"""The resolved 3D sensor's returns, streamed from the log in gated batches.

Points stay in the sensor's own frame (the scanner's, or the actuated laser's scan plane) with
their absolute times (the mount's ``time_offset`` added); placing them — through the motor for
an actuated lidar, then the mount and the trajectory — is the unwinding's job. Memory is bounded
by one batch.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.geometry.gating import Gating, gate_mask
from lasermap_cli.io.logs import Log
from lasermap_cli.io.sensors import ResolvedScanner

__all__ = ["PointBatch", "scanner_batches"]


@dataclass(frozen=True)
class PointBatch:
    """Gated returns of consecutive messages, and what the gate saw.

    xyz: (N, 3) float64 in the sensor frame; time: (N,) absolute log time + time offset;
    slice_index: (N,) the message each came from (counting every message of the topic);
    intensity: (N,) float32; beam: (N,) ring (PointCloud2) or beam index (LaserScan).
    points_in / dropped_range / dropped_blind_sector / slices: counts of the batch's input.
    """

    xyz: NDArray[np.float64]
    time: NDArray[np.float64]
    slice_index: NDArray[np.int64]
    intensity: NDArray[np.float32]
    beam: NDArray[np.int32]
    points_in: int
    dropped_range: int
    dropped_blind_sector: int
    slices: int

    def __len__(self) -> int:
        return len(self.time)


def scanner_batches(
    log: Log, scanner: ResolvedScanner, gating: Gating, batch_points: int = 1_000_000
) -> Iterator[PointBatch]:
    """The sensor's valid returns in batches of about ``batch_points`` points, gated."""
    offset = np.float64(scanner.time_offset)
    if scanner.kind == "pointcloud2":
        for batch in log.slice_batches(scanner.topic, max_points=batch_points):
            keep, d_range, d_blind = gate_mask(batch.xyz, gating)
            idx = np.flatnonzero(keep)
            yield PointBatch(
                batch.xyz[idx],
                batch.time[idx] + offset,
                batch.slice_index[idx],
                batch.intensity[idx],
                batch.ring[idx],
                len(batch),
                d_range,
                d_blind,
                len(batch.slice_stamps),
            )
        return
    parts: list[
        tuple[NDArray[np.float64], NDArray[np.float64], int, NDArray[np.float32], NDArray[np.int32]]
    ] = []
    pending = 0

    def flush() -> PointBatch:
        nonlocal pending
        xyz = np.concatenate([p[0] for p in parts])
        times = np.concatenate([p[1] for p in parts]) + offset
        slice_index = np.concatenate([np.full(len(p[1]), p[2], np.int64) for p in parts])
        intensity = np.concatenate([p[3] for p in parts])
        beams = np.concatenate([p[4] for p in parts])
        slices = len(parts)
        parts.clear()
        pending = 0
        keep, d_range, d_blind = gate_mask(xyz, gating)
        idx = np.flatnonzero(keep)
        return PointBatch(
            xyz[idx],
            times[idx],
            slice_index[idx],
            intensity[idx],
            beams[idx],
            len(xyz),
            d_range,
            d_blind,
            slices,
        )

    for index, scan in enumerate(log.scans(scanner.topic)):
        ok = scan.valid
        r = scan.ranges[ok].astype(np.float64)
        a = scan.angles[ok]
        xyz = np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros(len(r))])
        inten = (
            scan.intensities[ok].astype(np.float32)
            if len(scan.intensities) == len(scan.ranges)
            else np.zeros(len(r), np.float32)
        )
        parts.append((xyz, scan.beam_times[ok], index, inten, np.flatnonzero(ok).astype(np.int32)))
        pending += len(r)
        if pending >= batch_points:
            yield flush()
    if parts:
        yield flush()
