"""Cloud filters for export: crop box, voxel down-sampling, statistical outliers, dynamic points.

Each returns the indices (or mask) of the points to keep, so every per-point attribute of a
`lasermap_cli.cloud.Cloud` follows with ``cloud.select(...)``.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from queue import Queue
from typing import NamedTuple

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from lasermap_cli.geometry.bounds import column_max, column_min
from lasermap_cli.geometry.hashgrid import dense_unique
from lasermap_cli.maps.raycast import cells_bound_3d, walk_cells_3d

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
    ijk = np.floor((xyz - column_min(xyz)) / size).astype(np.int64)
    dims = column_max(ijk) + 1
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
    origins = np.ascontiguousarray(origins, np.float64)
    lo = np.minimum(column_min(xyz), column_min(origins)) - voxel
    top = np.maximum(
        np.floor((column_max(xyz) - lo) / voxel), np.floor((column_max(origins) - lo) / voxel)
    )
    dims = (top + 2).astype(np.int64)
    keys = _voxel_keys_in(np.ascontiguousarray(xyz), lo, float(voxel), dims)
    # voxel → index of its hit voxel: a dense table when the box is small enough (then the
    # sorted keys come from it in linear time), else a search of the sorted keys
    dense = np.zeros(0, np.int32)
    if int(np.prod(dims)) <= 60_000_000:
        uniq, inverse, hit_count, dense = dense_unique(keys, int(np.prod(dims)))
    else:
        uniq, inverse, hit_count = np.unique(keys, return_inverse=True, return_counts=True)
        inverse = inverse.reshape(-1)
    del keys
    t_min = np.full(len(uniq), np.inf)
    t_max = np.full(len(uniq), -np.inf)
    np.minimum.at(t_min, inverse, times)
    np.maximum.at(t_max, inverse, times)
    rays = np.arange(0, n, max(int(ray_step), 1))
    walk = _Walk(
        xyz,
        origins,
        np.asarray(times, np.float64),
        lo,
        float(voxel),
        ray_margin,
        ray_fraction,
        dims,
        dense,
        uniq,
        t_min,
        t_max,
        float(min_time_gap),
    )
    passes, traversed, cast = _passes(walk, rays, progress)
    dyn_voxel = (passes >= max(int(min_passes), 1)) & (passes > ratio * hit_count)
    return DynamicRemoval(
        dynamic=dyn_voxel[inverse],
        voxels_hit=len(uniq),
        voxels_dynamic=int(dyn_voxel.sum()),
        rays_cast=cast,
        cells_traversed=int(traversed),
    )


class _Walk(NamedTuple):
    """What every chunk of rays of `dynamic_points` walks against (voxel grid, hit voxels)."""

    xyz: F64
    origins: F64
    times: F64
    lo: F64
    voxel: float
    margin: float
    fraction: float
    dims: NDArray[np.int64]
    dense: NDArray[np.int32]
    uniq: NDArray[np.int64]
    t_min: F64
    t_max: F64
    min_time_gap: float


def _passes(
    walk: _Walk,
    rays: NDArray[np.int64],
    progress: Callable[[int], None] | None,
    *,
    chunk: int = 1 << 18,
) -> tuple[NDArray[np.int64], int, int]:
    """Pass-through counts per hit voxel, the voxels visited and the rays cast: chunks of
    ``rays`` (`_segments`, then `_count_passes`) on one thread per core (both release the GIL),
    each thread adding into its own counts (a shared array would race), so the sum is the
    single-threaded count exactly. The progress bar advances in ray order, from this thread."""
    workers = max(min(os.cpu_count() or 1, -(-len(rays) // chunk)), 1)
    counts = Queue[NDArray[np.int64]]()
    for _ in range(workers):
        counts.put(np.zeros(len(walk.uniq), np.int64))

    def run(a: int) -> tuple[int, int]:
        own = counts.get()
        try:
            g0, g1, t = _segments(
                walk.xyz,
                walk.origins,
                walk.times,
                rays[a : a + chunk],
                walk.lo,
                walk.voxel,
                walk.margin,
                walk.fraction,
            )
            visited = _count_passes(
                g0,
                g1,
                t,
                walk.dims,
                walk.dense,
                walk.uniq,
                walk.t_min,
                walk.t_max,
                walk.min_time_gap,
                own,
            )
            return int(visited), len(t)
        finally:
            counts.put(own)

    traversed = cast = 0
    starts = range(0, len(rays), chunk)
    with ThreadPoolExecutor(max_workers=workers) as pool:
        for a, (visited, walked) in zip(starts, pool.map(run, starts), strict=True):
            traversed += visited
            cast += walked
            if progress is not None:
                progress(min(a + chunk, len(rays)))
    total = np.zeros(len(walk.uniq), np.int64)
    for _ in range(workers):
        total += counts.get()
    return total, traversed, cast


@njit(cache=True, parallel=True)
def _voxel_keys_in(xyz: F64, lo: F64, voxel: float, dims: NDArray[np.int64]) -> NDArray[np.int64]:
    """Flat voxel key of every point in the grid of corner ``lo`` and shape ``dims``."""
    keys = np.empty(len(xyz), np.int64)
    for k in prange(len(xyz)):
        i = np.int64(np.floor((xyz[k, 0] - lo[0]) / voxel))
        j = np.int64(np.floor((xyz[k, 1] - lo[1]) / voxel))
        m = np.int64(np.floor((xyz[k, 2] - lo[2]) / voxel))
        keys[k] = (i * dims[1] + j) * dims[2] + m
    return keys


@njit(cache=True, nogil=True)
def _segments(
    xyz: F64,
    origins: F64,
    times: F64,
    rays: NDArray[np.int64],
    lo: F64,
    voxel: float,
    margin: float,
    fraction: float,
) -> tuple[F64, F64, F64]:
    """The walked part of each ray (voxel units): origin to ``margin + fraction × range``
    before its point; rays too short for a voxel are left out. Returns (g0, g1, times)."""
    g0 = np.empty((len(rays), 3))
    g1 = np.empty((len(rays), 3))
    t = np.empty(len(rays))
    m = 0
    for r in range(len(rays)):
        k = rays[r]
        vx = xyz[k, 0] - origins[k, 0]
        vy = xyz[k, 1] - origins[k, 1]
        vz = xyz[k, 2] - origins[k, 2]
        dist = np.sqrt(vx * vx + vy * vy + vz * vz)
        stop = margin + fraction * dist
        if not dist > stop + voxel:
            continue
        scale = (dist - stop) / dist
        for axis, v in ((0, vx), (1, vy), (2, vz)):
            g0[m, axis] = (origins[k, axis] - lo[axis]) / voxel
            g1[m, axis] = (origins[k, axis] + v * scale - lo[axis]) / voxel
        t[m] = times[k]
        m += 1
    return g0[:m], g1[:m], t[:m]


@njit(cache=True, nogil=True)
def _count_passes(
    g0: F64,
    g1: F64,
    ray_time: F64,
    dims: NDArray[np.int64],
    dense: NDArray[np.int32],
    uniq: NDArray[np.int64],
    t_min: F64,
    t_max: F64,
    min_time_gap: float,
    passes: NDArray[np.int64],
) -> int:
    """Walk every ray ``g0 → g1`` (voxel units, `walk_cells_3d`) and count a pass in each voxel
    with hits (``dense`` index, or a search of the sorted ``uniq`` keys when ``dense`` is
    empty) whose hit times lie more than ``min_time_gap`` from the ray's time; returns the
    voxels visited."""
    traversed = 0
    ny, nz = dims[1], dims[2]
    cells = np.empty((cells_bound_3d(g0, g1), 3), np.int64)
    for r in range(len(g0)):
        n = walk_cells_3d(g0[r, 0], g0[r, 1], g0[r, 2], g1[r, 0], g1[r, 1], g1[r, 2], cells)
        traversed += n
        t = ray_time[r]
        for j in range(n):
            ix, iy, iz = cells[j, 0], cells[j, 1], cells[j, 2]
            if ix < 0 or iy < 0 or iz < 0 or iy >= ny or iz >= nz:
                continue
            flat = (ix * ny + iy) * nz + iz
            if len(dense):
                pos = dense[flat] if flat < len(dense) else -1
            else:
                pos = np.searchsorted(uniq, flat)
                if pos >= len(uniq) or uniq[pos] != flat:
                    pos = -1
            if pos >= 0 and (t < t_min[pos] - min_time_gap or t > t_max[pos] + min_time_gap):
                passes[pos] += 1
    return traversed
