"""Cloud filters for export: crop box, voxel down-sampling, statistical outliers, dynamic points.

Each returns the indices (or mask) of the points to keep, so every per-point attribute of a
`lasermap_cli.cloud.Cloud` follows with ``cloud.select(...)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.maps.raycast import segment_cells_batched

__all__ = [
    "DynamicParams",
    "DynamicRemoval",
    "crop_mask",
    "dynamic_points",
    "statistical_inliers",
    "voxel_representatives",
]

F64 = NDArray[np.float64]


def crop_mask(xyz: F64, box: tuple[float, float, float, float, float, float]) -> NDArray[np.bool_]:
    """Points inside ``box`` = (xmin, ymin, zmin, xmax, ymax, zmax), bounds included."""
    lo = np.asarray(box[:3], np.float64)
    hi = np.asarray(box[3:], np.float64)
    return np.all((xyz >= lo) & (xyz <= hi), axis=1)


def _voxel_keys(xyz: F64, size: float) -> NDArray[np.int64]:
    ijk = np.floor((xyz - xyz.min(axis=0)) / size).astype(np.int64)
    dims = ijk.max(axis=0) + 1
    return (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]


def voxel_representatives(xyz: F64, size: float) -> NDArray[np.intp]:
    """One point per occupied voxel of edge ``size`` m: the one nearest the voxel's centroid.

    Keeping a real point (not the centroid) keeps its time, intensity and slice consistent.
    Returned indices are sorted (the cloud's order, usually time order, is kept).
    """
    if len(xyz) == 0:
        return np.zeros(0, np.intp)
    keys = _voxel_keys(xyz, size)
    order = np.argsort(keys, kind="stable")
    k = keys[order]
    starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
    counts = np.diff(np.r_[starts, len(k)])
    p = xyz[order]
    centroid = np.add.reduceat(p, starts, axis=0) / counts[:, None]
    d2 = np.sum((p - np.repeat(centroid, counts, axis=0)) ** 2, axis=1)
    group = np.repeat(np.arange(len(starts)), counts)
    # per group, the position of the minimum distance: sort by (group, d2) and take the first
    best = np.lexsort((d2, group))[starts]
    return np.sort(order[best])


def statistical_inliers(
    xyz: F64, *, neighbors: int = 20, std_ratio: float = 2.0
) -> NDArray[np.intp]:
    """Indices kept by open3d's statistical outlier removal (mean distance to ``neighbors``
    nearest points within ``std_ratio`` standard deviations of the cloud's average)."""
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(xyz)))
    _, index = pcd.remove_statistical_outlier(
        nb_neighbors=int(neighbors), std_ratio=float(std_ratio)
    )
    return np.sort(np.asarray(index, dtype=np.intp))


@dataclass(frozen=True)
class DynamicRemoval:
    """Result of `dynamic_points`: the mask of dynamic points and the figures behind it."""

    dynamic: NDArray[np.bool_]
    voxels_hit: int
    voxels_dynamic: int
    rays_cast: int
    cells_traversed: int


@dataclass(frozen=True)
class DynamicParams:
    """Parameters of `dynamic_points` (its docstring says what each does; m, s)."""

    voxel: float = 0.2
    min_time_gap: float = 2.0
    ray_margin: float = 0.3
    ray_fraction: float = 0.1
    ray_step: int = 1
    ratio: float = 1.0
    min_passes: int = 2


def dynamic_points(
    xyz: F64,
    times: F64,
    origins: F64,
    params: DynamicParams = DynamicParams(),
    *,
    progress: Callable[[int], None] | None = None,
) -> DynamicRemoval:
    """Points in voxels that other passes observed as free (people walking by).

    Voxelise at ``voxel`` m; cast the ray of every ``ray_step``-th point from its sensor origin
    (``origins``: (N, 3), map frame) with the exact 3D traversal of
    `lasermap_cli.maps.raycast`, stopping ``ray_margin`` m + ``ray_fraction`` × range before
    the point: a ray meeting a surface at a grazing angle (the floor far away) runs inside that
    surface's voxels for a stretch that grows with range, and must not clear them. Each traversal of a voxel that has hits is a
    *pass-through*; it counts against the voxel when its time lies more than ``min_time_gap``
    s outside the span of the voxel's hit times (another pass of the survey). A voxel is dynamic
    when those passes number at least ``min_passes`` and exceed ``ratio`` × its hit count; all
    its points are dropped.
    """
    voxel, min_time_gap, ray_margin = params.voxel, params.min_time_gap, params.ray_margin
    ray_fraction, ray_step, ratio = params.ray_fraction, params.ray_step, params.ratio
    min_passes = params.min_passes
    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    n = len(xyz)
    if n == 0:
        return DynamicRemoval(np.zeros(0, bool), 0, 0, 0, 0)
    lo = np.minimum(xyz.min(axis=0), origins.min(axis=0)) - voxel
    ijk = np.floor((xyz - lo) / voxel).astype(np.int64)
    dims = np.maximum(ijk.max(axis=0), np.floor((origins.max(axis=0) - lo) / voxel)) + 2
    dims = dims.astype(np.int64)
    keys = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    uniq, inverse, hit_count = np.unique(keys, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    t_min = np.full(len(uniq), np.inf)
    t_max = np.full(len(uniq), -np.inf)
    np.minimum.at(t_min, inverse, times)
    np.maximum.at(t_max, inverse, times)
    passes = np.zeros(len(uniq), np.int64)
    rays = np.arange(0, n, max(int(ray_step), 1))
    vec = xyz[rays] - origins[rays]
    dist = np.linalg.norm(vec, axis=1)
    stop = ray_margin + ray_fraction * dist
    keep = dist > stop + voxel
    rays = rays[keep]
    scale = ((dist[keep] - stop[keep]) / dist[keep])[:, None]
    g0 = (origins[rays] - lo) / voxel
    g1 = (origins[rays] + vec[keep] * scale - lo) / voxel
    # voxel → index of its hit voxel: a dense table when the box is small enough, else a search
    dense = None
    if int(np.prod(dims)) <= 60_000_000:
        dense = np.full(int(np.prod(dims)), -1, np.int32 if len(uniq) < 2**31 else np.int64)
        dense[uniq] = np.arange(len(uniq))
    traversed = 0
    for offset, seg, cells, _ in segment_cells_batched(g0, g1):
        traversed += len(seg)
        flat = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
        if dense is not None:
            pos = dense[flat]
            found = pos >= 0
        else:
            pos = np.minimum(np.searchsorted(uniq, flat), len(uniq) - 1)
            found = uniq[pos] == flat
        v = pos[found]
        t = times[rays[offset + seg[found]]]
        other = (t < t_min[v] - min_time_gap) | (t > t_max[v] + min_time_gap)
        passes += np.bincount(v[other], minlength=len(uniq))
        if progress is not None and len(seg):
            progress(int(seg[-1]) + 1)
    dyn_voxel = (passes >= max(int(min_passes), 1)) & (passes > ratio * hit_count)
    return DynamicRemoval(
        dynamic=dyn_voxel[inverse],
        voxels_hit=len(uniq),
        voxels_dynamic=int(dyn_voxel.sum()),
        rays_cast=len(rays),
        cells_traversed=int(traversed),
    )
