"""Per-voxel sums of a cloud, built chunk by chunk: the streaming half of the surfel map.

A voxel (edge ``voxel_size``, index ``floor(p / voxel_size)`` in the map frame) keeps the
point count n, Σq and Σqqᵀ of its points q taken *relative to the voxel's centre* (so the
second moments stay well conditioned far from the origin), Σv of the unit view directions
(point → sensor) and the OR of their view bits (`views`). Sums of disjoint chunks add up to the
sums of their union, so `SurfelAccumulator` merges chunk after chunk and the memory grows with
the voxels, never the points. Keys pack the three voxel indices into one int64 (21 bits each,
±2²⁰ voxels: ±104 km at 0.1 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from lasermap_cli.errors import InputError
from lasermap_cli.surfels.views import AZIMUTH_BINS, ELEVATION_BINS

__all__ = [
    "SUM_COLUMNS",
    "SurfelAccumulator",
    "VoxelSums",
    "combine",
    "unpack_keys",
    "voxel_keys",
]

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]
_BITS = 21
_BIAS = 1 << (_BITS - 1)
_MASK = (1 << _BITS) - 1
#: the columns of `VoxelSums.sums`: Σq (3), Σqqᵀ (xx xy xz yy yz zz), Σv (3)
SUM_COLUMNS = ("qx", "qy", "qz", "qxx", "qxy", "qxz", "qyy", "qyz", "qzz", "vx", "vy", "vz")


def voxel_keys(ijk: I64) -> I64:
    """One int64 per voxel index triple (N, 3); `InputError` beyond ±2²⁰ voxels."""
    ijk = np.asarray(ijk, np.int64).reshape(-1, 3)
    if len(ijk) and (ijk.min() < -_BIAS or ijk.max() >= _BIAS):
        raise InputError(
            f"points lie more than {_BIAS} voxels from the map origin: use a coarser voxel"
        )
    b = ijk + _BIAS
    return np.asarray((b[:, 0] << (2 * _BITS)) | (b[:, 1] << _BITS) | b[:, 2], np.int64)


def unpack_keys(keys: I64) -> I64:
    """(N, 3) voxel indices of `voxel_keys` output."""
    keys = np.asarray(keys, np.int64)
    return (
        np.column_stack(
            [(keys >> (2 * _BITS)) & _MASK, (keys >> _BITS) & _MASK, keys & _MASK]
        ).astype(np.int64)
        - _BIAS
    )


@dataclass(frozen=True)
class VoxelSums:
    """Sums of the occupied voxels, sorted by key: ``keys`` (V,), ``counts`` (V,) int64,
    ``sums`` (V, 12) in `SUM_COLUMNS` order, ``views`` (V,) uint32 bitmask."""

    voxel_size: float
    keys: I64
    counts: I64
    sums: F64
    views: NDArray[np.uint32]

    def __len__(self) -> int:
        return len(self.keys)

    @classmethod
    def empty(cls, voxel_size: float) -> VoxelSums:
        return cls(
            voxel_size,
            np.zeros(0, np.int64),
            np.zeros(0, np.int64),
            np.zeros((0, len(SUM_COLUMNS))),
            np.zeros(0, np.uint32),
        )

    @classmethod
    def of_points(cls, points: F64, origins: F64, voxel_size: float) -> VoxelSums:
        """The sums of one chunk: points (N, 3) and the sensor position of each (N, 3)."""
        points = np.asarray(points, np.float64).reshape(-1, 3)
        origins = np.asarray(origins, np.float64).reshape(-1, 3)
        if len(origins) != len(points):
            raise InputError(f"{len(points)} points but {len(origins)} sensor origins")
        if len(points) == 0:
            return cls.empty(voxel_size)
        ijk = np.floor(points / voxel_size).astype(np.int64)
        keys = voxel_keys(ijk)
        order = np.argsort(keys, kind="stable")
        sorted_keys = keys[order]
        starts = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
        sums = np.zeros((len(starts), len(SUM_COLUMNS)))
        views = np.zeros(len(starts), np.uint32)
        counts = np.diff(np.r_[starts, len(keys)]).astype(np.int64)
        _run_sums(points, origins, order, starts, ijk[order[starts]], voxel_size, sums, views)
        return cls(voxel_size, sorted_keys[starts], counts, sums, views)

    def merge(self, other: VoxelSums) -> VoxelSums:
        """The sums of both (disjoint sets of points): counts and sums add, view bits OR."""
        return combine([self, other])


def combine(parts: list[VoxelSums]) -> VoxelSums:
    """The sums of all ``parts`` (of disjoint sets of points) in one sort."""
    if not parts:
        raise ValueError("nothing to combine")
    if len({p.voxel_size for p in parts}) > 1:
        raise ValueError("cannot merge sums of different voxel sizes")
    full = [p for p in parts if len(p)]
    if len(full) <= 1:
        return full[0] if full else parts[0]
    parts = full
    keys = np.concatenate([p.keys for p in parts])
    order = np.argsort(keys, kind="stable")
    keys = keys[order]
    starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
    return VoxelSums(
        parts[0].voxel_size,
        keys[starts],
        np.add.reduceat(np.concatenate([p.counts for p in parts])[order], starts),
        np.add.reduceat(np.concatenate([p.sums for p in parts])[order], starts, axis=0),
        np.bitwise_or.reduceat(np.concatenate([p.views for p in parts])[order], starts).astype(
            np.uint32
        ),
    )


class SurfelAccumulator:
    """Collects `VoxelSums` chunk by chunk (`add`); `sums` holds everything added so far.

    Chunk sums wait in a list until they hold as many voxels as the merged sums, then all are
    merged in one sort: each voxel is re-sorted O(log chunks) times, not once per chunk.
    """

    def __init__(self, voxel_size: float) -> None:
        if not voxel_size > 0:
            raise InputError(f"the voxel size must be positive, got {voxel_size}")
        self.voxel_size = float(voxel_size)
        self.points = 0
        self._merged = VoxelSums.empty(self.voxel_size)
        self._pending: list[VoxelSums] = []
        self._pending_voxels = 0

    def add(self, points: F64, origins: F64) -> None:
        """Add a chunk of points (N, 3) seen from ``origins`` (N, 3), map frame, metres."""
        part = VoxelSums.of_points(points, origins, self.voxel_size)
        self.points += len(points)
        if len(part) == 0:
            return
        self._pending.append(part)
        self._pending_voxels += len(part)
        if self._pending_voxels >= len(self._merged):
            self._flush()

    @property
    def sums(self) -> VoxelSums:
        """Everything added so far, merged."""
        self._flush()
        return self._merged

    def _flush(self) -> None:
        if self._pending:
            self._merged = combine([self._merged, *self._pending])
            self._pending, self._pending_voxels = [], 0


@njit(cache=True, nogil=True)
def _run_sums(
    points: F64,
    origins: F64,
    order: I64,
    starts: I64,
    run_ijk: I64,
    voxel: float,
    sums: F64,
    views: NDArray[np.uint32],
) -> None:
    """Fill ``sums`` (`SUM_COLUMNS`) and ``views`` of each run of points (``order`` sorted by
    voxel, runs beginning at ``starts``): one pass, no per-point temporaries. The view bit is
    `views.view_bits`'s (tested against it)."""
    n = len(order)
    two_pi = 2.0 * math.pi
    for r in range(len(starts)):
        end = starts[r + 1] if r + 1 < len(starts) else n
        cx = (run_ijk[r, 0] + 0.5) * voxel
        cy = (run_ijk[r, 1] + 0.5) * voxel
        cz = (run_ijk[r, 2] + 0.5) * voxel
        mask = np.uint32(0)
        for k in range(starts[r], end):
            p = order[k]
            qx, qy, qz = points[p, 0] - cx, points[p, 1] - cy, points[p, 2] - cz
            sums[r, 0] += qx
            sums[r, 1] += qy
            sums[r, 2] += qz
            sums[r, 3] += qx * qx
            sums[r, 4] += qx * qy
            sums[r, 5] += qx * qz
            sums[r, 6] += qy * qy
            sums[r, 7] += qy * qz
            sums[r, 8] += qz * qz
            vx = origins[p, 0] - points[p, 0]
            vy = origins[p, 1] - points[p, 1]
            vz = origins[p, 2] - points[p, 2]
            norm = max(math.sqrt(vx * vx + vy * vy + vz * vz), 1e-12)
            vx, vy, vz = vx / norm, vy / norm, vz / norm
            sums[r, 9] += vx
            sums[r, 10] += vy
            sums[r, 11] += vz
            azimuth = math.atan2(vy, vx)
            if azimuth < 0.0:
                azimuth += two_pi
            a = min(int(azimuth * (AZIMUTH_BINS / two_pi)), AZIMUTH_BINS - 1)
            e = min(max(int((vz + 1.0) * (ELEVATION_BINS / 2.0)), 0), ELEVATION_BINS - 1)
            mask |= np.uint32(1) << np.uint32(e * AZIMUTH_BINS + a)
        views[r] = mask
