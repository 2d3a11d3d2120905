"""Navigation maps from a surfel map (paper 004, Kläß et al., §5): region growing over the floor.

Exploration of the traversable surface. *Floor surfels* are near-horizontal (normal within
``max_slope_deg`` of +z, facing up, planarity ≥ ``min_planarity``) or flat (vertical spread σ_z
at most ``floor_thickness``: a single scan line across the floor defines no normal; taken as
horizontal). The region starts from the
walked path: the carrier stood on the floor, so every voxel column within ``path_radius`` of a
pose gets a flat virtual floor surfel at the height of the lowest floor surfel within
``seed_radius`` below that pose (a scanner whose lowest beam points 40° down never sees the
floor at its feet). From there the region grows from a surfel to a floor surfel of a
4-neighbouring voxel column when

- the gap between the two surfels' planes, both evaluated at the midpoint of the common voxel
  border (Fig. 4), is at most ``step_height`` (so a step the robot can take, not a hole or a
  ledge), and
- nothing lies in the robot's height band above the new surfel: no surfel of its column
  reaches into ``(z + step_height, z + robot_height]`` (each surfel spans its mean z ± √(3σ_zz),
  at most half a voxel).

Rasterisation, ``subdivision`` cells per voxel edge (5 cm at 10 cm voxels): a reached surfel's
voxel is free. Every surfel in the band above the floor (the reached floor of its column, else
that of the nearest reached column within ``floor_reach``) is projected into the plane (samples
of its mean ± √3σ along its two major axes, clipped to its voxel) and its cells are occupied. A
*border* column — a floor surfel that passed the gap test but not the band test, e.g. the foot
of a wall — is resolved per cell against the (near-vertical) surfels that block it: a cell on
the line of a surfel is occupied, a cell on its viewed side (the normal's) free, a cell behind
it free only when a view direction of that surfel lies behind it, else unknown (§5: "If one side
of a surfel has not been viewed, we mark the corresponding cells unknown"). What the region
never reached stays unknown.

Not modelled (no ray tracing in the surfel map): voxels in the band that no ray crossed count
as empty where the floor beneath was seen, as in `lasermap_cli.maps.navigation`; people who
walked through the survey leave obstacles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from lasermap_cli.errors import StageError
from lasermap_cli.surfels import SurfelMap, bin_directions

__all__ = ["SurfelNavigationMap", "SurfelNavigationParams", "surfel_navigation_map"]

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]
UNKNOWN, FREE, OCCUPIED = -1, 0, 100
_SAMPLES = 5  # footprint samples per major axis of an obstacle surfel (5 × 5)


@dataclass(frozen=True)
class SurfelNavigationParams:
    """The robot and the floor (see the module docstring); heights and distances in metres."""

    subdivision: int = 2
    robot_height: float = 1.0
    step_height: float = 0.1
    max_slope_deg: float = 15.0
    min_planarity: float = 0.5
    floor_thickness: float = 0.01
    seed_radius: float = 3.0
    seed_depth: float = 2.5
    floor_reach: float = 1.0
    pose_spacing: float = 0.2
    path_radius: float = 0.3


@dataclass(frozen=True)
class SurfelNavigationMap:
    """(H, W) int8 states (−1/0/100, row 0 = lowest y), cell size, lower-left corner (x, y), the
    median height of the reached floor and how many surfels were reached / border columns."""

    data: NDArray[np.int8]
    resolution: float
    origin: tuple[float, float]
    floor_height: float
    reached: int
    border: int


def surfel_navigation_map(
    surfels: SurfelMap,
    poses_xyz: F64,
    params: SurfelNavigationParams = SurfelNavigationParams(),
) -> SurfelNavigationMap:
    """Navigation map of ``surfels`` explored from the trajectory positions ``poses_xyz`` (P, 3,
    map frame); `StageError` when no floor lies under the trajectory."""
    if len(surfels) == 0:
        raise StageError("the surfel map is empty: no navigation map")
    voxel = surfels.voxel_size
    sub = max(int(params.subdivision), 1)
    lo = surfels.index[:, :2].min(axis=0)
    origin_xy = lo.astype(np.float64) * voxel
    ci, cj = (surfels.index[:, 0] - lo[0]), (surfels.index[:, 1] - lo[1])
    w, h = int(ci.max()) + 1, int(cj.max()) + 1
    col = cj * w + ci
    cos_slope = math.cos(math.radians(params.max_slope_deg))
    tilted = (surfels.normal[:, 2] >= cos_slope) & (surfels.planarity >= params.min_planarity)
    # a voxel crossed by one scan line along the floor has no defined normal, but it is flat
    flat = np.sqrt(np.maximum(surfels.covariance[:, 5], 0.0)) <= params.floor_thickness
    floor_ok = tilted | flat
    surfel_normal = np.where((flat & ~tilted)[:, None], (0.0, 0.0, 1.0), surfels.normal)
    # the floor under each pose: the lowest floor surfel near it
    poses = _thin_poses(np.asarray(poses_xyz, np.float64).reshape(-1, 3), params.pose_spacing)
    order = np.lexsort((surfels.index[:, 2], col))
    pose_floor = _pose_floor(
        poses,
        np.searchsorted(col[order], np.arange(w * h + 1)).astype(np.int64),
        w,
        h,
        np.ascontiguousarray(surfels.mean[order]),
        floor_ok[order],
        origin_xy,
        voxel,
        params.seed_radius,
        params.seed_depth,
    )
    found = np.isfinite(pose_floor)
    if not found.any():
        raise StageError(
            "no floor surfel under the trajectory: is the trajectory in the map's frame?"
        )
    # the walked path is floor: a flat virtual surfel per column it crossed, the region's seeds
    path_col, path_z = _path_columns(
        poses[found], pose_floor[found], params.path_radius, origin_xy, voxel, w, h
    )
    path_ij = np.column_stack([path_col % w, path_col // w])
    n_real = len(surfels)
    col_all = np.r_[col, path_col]
    index_all = np.vstack(
        [
            surfels.index,
            np.column_stack([path_ij + lo, np.floor(path_z / voxel).astype(np.int64)]),
        ]
    )
    path_mean = np.column_stack([(path_ij + lo + 0.5) * voxel, path_z])
    path_normal = np.tile([0.0, 0.0, 1.0], (len(path_col), 1))
    order = np.lexsort((index_all[:, 2], col_all))
    col_start = np.searchsorted(col_all[order], np.arange(w * h + 1)).astype(np.int64)
    mean = np.ascontiguousarray(np.vstack([surfels.mean, path_mean])[order])
    normal = np.ascontiguousarray(np.vstack([surfel_normal, path_normal])[order])
    covariance = np.vstack([surfels.covariance, np.zeros((len(path_col), 6))])[order]
    view_mask = np.r_[surfels.view_mask, np.zeros(len(path_col), np.uint32)][order]
    virtual = order >= n_real
    half_z = np.minimum(np.sqrt(np.maximum(covariance[:, 5], 0.0) * 3.0), voxel / 2)
    floor_ok = np.r_[floor_ok, np.ones(len(path_col), bool)][order]
    seeds = np.flatnonzero(virtual)
    reached, border = _grow(
        seeds,
        col_start,
        w,
        h,
        mean,
        normal,
        half_z,
        floor_ok,
        origin_xy,
        voxel,
        params.step_height,
        params.robot_height,
    )
    data = np.full((h * sub, w * sub), UNKNOWN, np.int8)
    order_col = col_all[order]
    _fill_columns(data, order_col[reached], w, sub, FREE)
    floor_col = np.full(w * h, np.inf)
    np.minimum.at(floor_col, order_col[reached], mean[reached, 2])
    floor_col = _reach_floor(floor_col.reshape(h, w), params.floor_reach / voxel).reshape(-1)
    band_floor = floor_col[order_col]
    in_band = (
        np.isfinite(band_floor)
        & ~reached
        & ~virtual
        & (mean[:, 2] + half_z > band_floor + params.step_height)
        & (mean[:, 2] - half_z <= band_floor + params.robot_height)
    )
    back_seen = _back_viewed(normal, view_mask)
    _resolve_border(
        data,
        np.flatnonzero(border),
        col_start,
        w,
        sub,
        mean,
        normal,
        half_z,
        back_seen,
        origin_xy,
        voxel,
        params.step_height,
        params.robot_height,
    )
    obstacles = np.flatnonzero(in_band)
    _mark_footprints(
        data,
        covariance[obstacles],
        mean[obstacles],
        index_all[order][obstacles],
        lo,
        voxel,
        sub,
    )
    return SurfelNavigationMap(
        data=data,
        resolution=voxel / sub,
        origin=(float(origin_xy[0]), float(origin_xy[1])),
        floor_height=float(np.median(mean[reached, 2])),
        reached=int((reached & ~virtual).sum()),
        border=int(border.sum()),
    )


def _thin_poses(poses: F64, spacing: float) -> F64:
    """The poses at least ``spacing`` m apart along the path (a 400 Hz trajectory repeats)."""
    if len(poses) == 0:
        return poses
    step = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(poses, axis=0), axis=1))]
    keep = np.r_[True, np.diff(np.floor(step / max(spacing, 1e-6))) > 0]
    return np.ascontiguousarray(poses[keep])


def _reach_floor(floor: F64, reach_cells: float) -> F64:
    """Each column's floor height: its own reached floor, else the nearest reached column's
    within ``reach_cells`` (a wall's column borrows the floor beside it), else inf."""
    from scipy.ndimage import distance_transform_edt

    missing = ~np.isfinite(floor)
    if missing.all():
        return floor
    dist, (ii, jj) = distance_transform_edt(missing, return_indices=True)
    filled = floor[ii, jj]
    return np.where(dist <= reach_cells, filled, np.inf)


def _back_viewed(normal: F64, mask: NDArray[np.uint32]) -> NDArray[np.bool_]:
    """Whether a surfel was seen from behind its normal (a view bin more than ~10° behind)."""
    behind = (bin_directions() @ normal.T).T < -0.17  # (V, 32)
    bits = ((mask[:, None] >> np.arange(32, dtype=np.uint32)) & 1).astype(bool)
    return np.asarray((bits & behind).any(axis=1))


@njit(cache=True, nogil=True)
def _plane_z(mean: F64, normal: F64, s: int, x: float, y: float) -> float:
    """Height of surfel ``s``'s plane at (x, y)."""
    return (
        mean[s, 2]
        - (normal[s, 0] * (x - mean[s, 0]) + normal[s, 1] * (y - mean[s, 1])) / (normal[s, 2])
    )


@njit(cache=True, nogil=True)
def _pose_floor(
    poses: F64,
    col_start: I64,
    w: int,
    h: int,
    mean: F64,
    floor_ok: NDArray[np.bool_],
    origin_xy: F64,
    voxel: float,
    radius: float,
    depth: float,
) -> F64:
    """Per pose, the height of the lowest floor surfel within ``radius`` and ``depth`` below it
    (NaN where none)."""
    out = np.full(len(poses), np.nan)
    r = math.ceil(radius / voxel)
    for p in range(len(poses)):
        pi = math.floor((poses[p, 0] - origin_xy[0]) / voxel)
        pj = math.floor((poses[p, 1] - origin_xy[1]) / voxel)
        best_z = np.inf
        for i in range(max(pi - r, 0), min(pi + r + 1, w)):
            for j in range(max(pj - r, 0), min(pj + r + 1, h)):
                if (i - pi) ** 2 + (j - pj) ** 2 > r * r:
                    continue
                c = j * w + i
                for s in range(col_start[c], col_start[c + 1]):
                    z = mean[s, 2]
                    if floor_ok[s] and poses[p, 2] - depth <= z < poses[p, 2] and z < best_z:
                        best_z = z
        if best_z < np.inf:
            out[p] = best_z
    return out


def _path_columns(
    poses: F64, floor: F64, radius: float, origin_xy: F64, voxel: float, w: int, h: int
) -> tuple[I64, F64]:
    """The columns within ``radius`` of the poses (at least each pose's own) and the floor
    height there (the lowest of the poses that cross it)."""
    r = max(math.ceil(radius / voxel), 0)
    di, dj = np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1))
    near = (di * voxel) ** 2 + (dj * voxel) ** 2 <= radius**2 + 1e-12
    di, dj = di[near], dj[near]
    pi = np.floor((poses[:, 0] - origin_xy[0]) / voxel).astype(np.int64)
    pj = np.floor((poses[:, 1] - origin_xy[1]) / voxel).astype(np.int64)
    i = (pi[:, None] + di[None, :]).reshape(-1)
    j = (pj[:, None] + dj[None, :]).reshape(-1)
    z = np.repeat(floor, len(di))
    inside = (i >= 0) & (i < w) & (j >= 0) & (j < h)
    cols = j[inside] * w + i[inside]
    unique, inverse = np.unique(cols, return_inverse=True)
    lowest = np.full(len(unique), np.inf)
    np.minimum.at(lowest, inverse, z[inside])
    return unique.astype(np.int64), lowest


@njit(cache=True, nogil=True)
def _clear(
    t: int, c: int, col_start: I64, mean: F64, half_z: F64, step: float, height: float
) -> bool:
    """No other surfel of column ``c`` reaches into the robot's band above surfel ``t``."""
    z = mean[t, 2]
    for u in range(col_start[c], col_start[c + 1]):
        if u != t and mean[u, 2] + half_z[u] > z + step and mean[u, 2] - half_z[u] <= z + height:
            return False
    return True


@njit(cache=True, nogil=True)
def _grow(
    seeds: I64,
    col_start: I64,
    w: int,
    h: int,
    mean: F64,
    normal: F64,
    half_z: F64,
    floor_ok: NDArray[np.bool_],
    origin_xy: F64,
    voxel: float,
    step: float,
    height: float,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Breadth-first region growing (module docstring): reached surfels and border surfels."""
    v = len(mean)
    col_of = np.empty(v, np.int64)
    for c in range(w * h):
        for s in range(col_start[c], col_start[c + 1]):
            col_of[s] = c
    reached = np.zeros(v, np.bool_)
    border = np.zeros(v, np.bool_)
    queue = np.empty(v, np.int64)
    tail = 0
    for s in seeds:
        if not reached[s] and _clear(s, col_of[s], col_start, mean, half_z, step, height):
            reached[s] = True
            queue[tail] = s
            tail += 1
    head = 0
    di = np.array([1, -1, 0, 0])
    dj = np.array([0, 0, 1, -1])
    while head < tail:
        s = queue[head]
        head += 1
        ci, cj = col_of[s] % w, col_of[s] // w
        for n in range(4):
            ni, nj = ci + di[n], cj + dj[n]
            if ni < 0 or nj < 0 or ni >= w or nj >= h:
                continue
            bx = origin_xy[0] + (ci + 0.5 + 0.5 * di[n]) * voxel
            by = origin_xy[1] + (cj + 0.5 + 0.5 * dj[n]) * voxel
            zs = _plane_z(mean, normal, s, bx, by)
            c = nj * w + ni
            best, best_gap = -1, step
            for t in range(col_start[c], col_start[c + 1]):
                if floor_ok[t]:
                    gap = abs(_plane_z(mean, normal, t, bx, by) - zs)
                    if gap <= best_gap:
                        best, best_gap = t, gap
            if best < 0 or reached[best] or border[best]:
                continue
            if _clear(best, c, col_start, mean, half_z, step, height):
                reached[best] = True
                queue[tail] = best
                tail += 1
            else:
                border[best] = True
    return reached, border


@njit(cache=True, nogil=True)
def _fill_columns(data: NDArray[np.int8], cols: I64, w: int, sub: int, value: int) -> None:
    for c in cols:
        ci, cj = c % w, c // w
        for a in range(sub):
            for b in range(sub):
                data[cj * sub + b, ci * sub + a] = value


@njit(cache=True, nogil=True)
def _resolve_border(
    data: NDArray[np.int8],
    border: I64,
    col_start: I64,
    w: int,
    sub: int,
    mean: F64,
    normal: F64,
    half_z: F64,
    back_seen: NDArray[np.bool_],
    origin_xy: F64,
    voxel: float,
    step: float,
    height: float,
) -> None:
    """The cells of each border column: against every surfel that blocks it, occupied on its
    line, free on its seen side(s), unknown behind it when that side was never seen."""
    res = voxel / sub
    v = len(mean)
    col_of = np.empty(v, np.int64)
    for c in range(len(col_start) - 1):
        for s in range(col_start[c], col_start[c + 1]):
            col_of[s] = c
    for t in border:
        c = col_of[t]
        ci, cj = c % w, c // w
        z = mean[t, 2]
        for a in range(sub):
            for b in range(sub):
                x = origin_xy[0] + (ci * sub + a + 0.5) * res
                y = origin_xy[1] + (cj * sub + b + 0.5) * res
                state = FREE
                for u in range(col_start[c], col_start[c + 1]):
                    if u == t or mean[u, 2] + half_z[u] <= z + step:
                        continue
                    if mean[u, 2] - half_z[u] > z + height:
                        continue
                    horizontal = math.hypot(normal[u, 0], normal[u, 1])
                    if horizontal < 0.7:  # a table top or a sloped surface: the whole cell
                        state = OCCUPIED
                        break
                    d = (normal[u, 0] * (x - mean[u, 0]) + normal[u, 1] * (y - mean[u, 1])) / (
                        horizontal
                    )
                    if abs(d) <= 0.5 * res:
                        state = OCCUPIED
                        break
                    if d < 0 and not back_seen[u]:
                        state = UNKNOWN
                row, column = cj * sub + b, ci * sub + a
                if data[row, column] != OCCUPIED:
                    data[row, column] = state


def _mark_footprints(
    data: NDArray[np.int8],
    covariance: F64,
    mean: F64,
    index: I64,
    lo: I64,
    voxel: float,
    sub: int,
) -> None:
    """Occupy the cells under each obstacle surfel: samples of its two major axes (±√3σ, the
    half-width of uniformly spread points) clipped to its voxel, projected into the plane."""
    if len(mean) == 0:
        return
    xx, xy, xz, yy, yz, zz = covariance.T
    matrices = np.stack(
        [np.stack([xx, xy, xz], -1), np.stack([xy, yy, yz], -1), np.stack([xz, yz, zz], -1)],
        axis=-2,
    )
    values, vectors = np.linalg.eigh(matrices)
    u = np.linspace(-1.0, 1.0, _SAMPLES)
    a, b = (g.reshape(-1) for g in np.meshgrid(u, u))
    half = np.sqrt(3.0 * np.maximum(values[:, 1:], 0.0))  # the two major axes
    offsets = a[None, :, None] * (half[:, None, 0:1] * vectors[:, None, :, 1]) + b[
        None, :, None
    ] * (half[:, None, 1:2] * vectors[:, None, :, 2])  # (S, 25, 3)
    box_lo = index.astype(np.float64) * voxel
    points = np.clip(
        mean[:, None, :] + offsets, box_lo[:, None, :], box_lo[:, None, :] + voxel * (1 - 1e-9)
    )
    res = voxel / sub
    gi = np.floor((points[..., 0] - lo[0] * voxel) / res).astype(np.int64).reshape(-1)
    gj = np.floor((points[..., 1] - lo[1] * voxel) / res).astype(np.int64).reshape(-1)
    h, w = data.shape
    gi, gj = np.clip(gi, 0, w - 1), np.clip(gj, 0, h - 1)
    data[gj, gi] = OCCUPIED
