"""Surfels from voxel sums: mean, covariance, normal, planarity (paper 004, §3).

Each voxel's points are summarised by a normal distribution (mean μ, covariance Σ, the
population covariance of its points). The normal is the eigenvector of Σ's smallest
eigenvalue (λ₁ ≤ λ₂ ≤ λ₃), turned towards the sensors that saw it (the sign that makes it
agree with the sum of the view directions). Planarity (λ₂ − λ₁) / λ₃ (the dimensionality
feature of Demantké et al. 2011, on variances) is near 1 for a flat patch spread over the voxel
and near 0 for a line or a blob, where the normal means little. A single scan line crossing a
voxel is such a line: its points span the plane of the line and the ray (range noise), so
λ₁ ≪ λ₂ and (λ₂ − λ₁) / λ₂ would call it flat while its normal is off by the incidence angle;
λ₂ ≪ λ₃ gives it away. Voxels with fewer than ``min_points`` points (isolated returns, grazing
edges) are left out: three points always lie in a plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.geometry.eigen3 import symmetric3_eigen
from lasermap_cli.surfels.accumulate import SurfelAccumulator, VoxelSums, unpack_keys

__all__ = ["SurfelMap", "SurfelParams", "build_surfel_map", "surfels_from_sums"]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class SurfelParams:
    """Voxel edge in metres and the fewest points of a surfel."""

    voxel_size: float = 0.1
    min_points: int = 4


@dataclass(frozen=True)
class SurfelMap:
    """V surfels on a voxel grid (map frame, metres): voxel index (V, 3) int64, mean (V, 3),
    covariance (V, 6: xx xy xz yy yz zz), unit normal (V, 3) facing the viewers, planarity (V,),
    point count (V,) and view bitmask (V,) uint32 (`lasermap_cli.surfels.views`)."""

    voxel_size: float
    index: NDArray[np.int64]
    mean: F64
    covariance: F64
    normal: F64
    planarity: F64
    count: NDArray[np.int64]
    view_mask: NDArray[np.uint32]

    def __len__(self) -> int:
        return len(self.count)

    def covariance_matrices(self) -> F64:
        """(V, 3, 3) covariances."""
        xx, xy, xz, yy, yz, zz = self.covariance.T
        return np.stack(
            [np.stack([xx, xy, xz], -1), np.stack([xy, yy, yz], -1), np.stack([xz, yz, zz], -1)],
            axis=-2,
        )


def surfels_from_sums(sums: VoxelSums, params: SurfelParams = SurfelParams()) -> SurfelMap:
    """The surfel of every voxel of ``sums`` with at least ``params.min_points`` points."""
    keep = sums.counts >= max(int(params.min_points), 1)
    n = sums.counts[keep].astype(np.float64)
    s = sums.sums[keep]
    index = unpack_keys(sums.keys[keep])
    mq = s[:, 0:3] / n[:, None]
    second = s[:, 3:9] / n[:, None]
    outer = np.column_stack(
        [
            mq[:, 0] * mq[:, 0],
            mq[:, 0] * mq[:, 1],
            mq[:, 0] * mq[:, 2],
            mq[:, 1] * mq[:, 1],
            mq[:, 1] * mq[:, 2],
            mq[:, 2] * mq[:, 2],
        ]
    )
    cov = second - outer
    xx, xy, xz, yy, yz, zz = cov.T
    values, normal = symmetric3_eigen(xx, yy, zz, xy, xz, yz)
    flip = np.einsum("ij,ij->i", normal, s[:, 9:12]) < 0
    normal[flip] *= -1.0
    largest = values[:, 2]
    planarity = np.where(
        largest > 0, (values[:, 1] - values[:, 0]) / np.where(largest > 0, largest, 1.0), 0.0
    )
    return SurfelMap(
        voxel_size=sums.voxel_size,
        index=index,
        mean=(index + 0.5) * sums.voxel_size + mq,
        covariance=cov,
        normal=normal,
        planarity=np.clip(planarity, 0.0, 1.0),
        count=sums.counts[keep].copy(),
        view_mask=sums.views[keep].copy(),
    )


def build_surfel_map(
    points: F64, origins: F64, params: SurfelParams = SurfelParams(), *, chunk_points: int = 0
) -> SurfelMap:
    """Surfel map of points (N, 3) seen from ``origins`` (N, 3) in one call; with
    ``chunk_points`` > 0 through the streaming accumulator, chunk by chunk (same result)."""
    acc = SurfelAccumulator(params.voxel_size)
    step = chunk_points if chunk_points > 0 else max(len(points), 1)
    for start in range(0, len(points), step):
        acc.add(points[start : start + step], origins[start : start + step])
    return surfels_from_sums(acc.sums, params)
