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
from typing import Any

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
    floor_ok, normal = _floor_candidates(surfels, params)
    real = _Columns.of(surfels, normal, floor_ok)
    poses = _thin_poses(np.asarray(poses_xyz, np.float64).reshape(-1, 3), params.pose_spacing)
    pose_floor = _pose_floor(
        poses,
        real.col_start,
        real.w,
        real.h,
        real.mean,
        real.floor_ok,
        real.origin_xy,
        real.voxel,
        params.seed_radius,
        params.seed_depth,
    )
    found = np.isfinite(pose_floor)
    if not found.any():
        raise StageError(
            "no floor surfel under the trajectory: is the trajectory in the map's frame?"
        )
    cols = real.with_path(poses[found], pose_floor[found], params.path_radius)
    reached, border = _grow(
        np.flatnonzero(cols.virtual),
        cols.col_start,
        cols.w,
        cols.h,
        cols.mean,
        cols.normal,
        cols.half_z,
        cols.floor_ok,
        cols.origin_xy,
        cols.voxel,
        params.step_height,
        params.robot_height,
    )
    sub = max(int(params.subdivision), 1)
    return SurfelNavigationMap(
        data=_rasterise(cols, reached, border, params, sub),
        resolution=cols.voxel / sub,
        origin=(float(cols.origin_xy[0]), float(cols.origin_xy[1])),
        floor_height=float(np.median(cols.mean[reached, 2])),
        reached=int((reached & ~cols.virtual).sum()),
        border=int(border.sum()),
    )


def _floor_candidates(
    surfels: SurfelMap, params: SurfelNavigationParams
) -> tuple[NDArray[np.bool_], F64]:
    """Which surfels may be floor, and the normals the region uses (flat ones: +z)."""
    cos_slope = math.cos(math.radians(params.max_slope_deg))
    tilted = (surfels.normal[:, 2] >= cos_slope) & (surfels.planarity >= params.min_planarity)
    # a voxel crossed by one scan line along the floor has no defined normal, but it is flat
    flat = np.sqrt(np.maximum(surfels.covariance[:, 5], 0.0)) <= params.floor_thickness
    normal = np.where((flat & ~tilted)[:, None], (0.0, 0.0, 1.0), surfels.normal)
    return tilted | flat, normal


@dataclass(frozen=True)
class _Columns:
    """Surfels sorted by voxel column (then height): column c = j·w + i holds the surfels
    ``col_start[c]:col_start[c + 1]``; ``virtual`` marks the walked path's floor surfels."""

    voxel: float
    lo: I64  # (2,) voxel index of column (0, 0)
    w: int
    h: int
    col_start: I64
    col: I64
    index: I64
    mean: F64
    normal: F64
    covariance: F64
    view_mask: NDArray[np.uint32]
    floor_ok: NDArray[np.bool_]
    virtual: NDArray[np.bool_]

    @property
    def origin_xy(self) -> F64:
        return np.asarray(self.lo, np.float64) * self.voxel

    @property
    def half_z(self) -> F64:
        """Half the vertical extent of each surfel: √(3σ_zz), at most half a voxel."""
        return np.minimum(np.sqrt(np.maximum(self.covariance[:, 5], 0.0) * 3.0), self.voxel / 2)

    @classmethod
    def of(cls, surfels: SurfelMap, normal: F64, floor_ok: NDArray[np.bool_]) -> _Columns:
        lo = surfels.index[:, :2].min(axis=0)
        ij = surfels.index[:, :2] - lo
        w, h = int(ij[:, 0].max()) + 1, int(ij[:, 1].max()) + 1
        return cls._sorted(
            surfels.voxel_size,
            lo,
            w,
            h,
            ij[:, 1] * w + ij[:, 0],
            surfels.index,
            surfels.mean,
            normal,
            surfels.covariance,
            surfels.view_mask,
            floor_ok,
            np.zeros(len(surfels), bool),
        )

    @classmethod
    def _sorted(
        cls,
        voxel: float,
        lo: I64,
        w: int,
        h: int,
        col: I64,
        index: I64,
        *columns: NDArray[Any],
    ) -> _Columns:
        order = np.lexsort((index[:, 2], col))
        mean, normal, covariance, view_mask, floor_ok, virtual = (
            np.ascontiguousarray(c[order]) for c in columns
        )
        return cls(
            voxel,
            lo,
            w,
            h,
            np.searchsorted(col[order], np.arange(w * h + 1)).astype(np.int64),
            col[order],
            index[order],
            mean,
            normal,
            covariance,
            view_mask,
            floor_ok,
            virtual,
        )

    def with_path(self, poses: F64, floor: F64, radius: float) -> _Columns:
        """These surfels and a flat virtual floor surfel in every column within ``radius`` of a
        pose, at the pose's ``floor`` height: the carrier walked there."""
        path_col, path_z = _path_columns(
            poses, floor, radius, self.origin_xy, self.voxel, self.w, self.h
        )
        n = len(path_col)
        ij = np.column_stack([path_col % self.w, path_col // self.w]) + self.lo
        index = np.column_stack([ij, np.floor(path_z / self.voxel).astype(np.int64)])
        return self._sorted(
            self.voxel,
            self.lo,
            self.w,
            self.h,
            np.r_[self.col, path_col],
            np.vstack([self.index, index]),
            np.vstack([self.mean, np.column_stack([(ij + 0.5) * self.voxel, path_z])]),
            np.vstack([self.normal, np.tile([0.0, 0.0, 1.0], (n, 1))]),
            np.vstack([self.covariance, np.zeros((n, 6))]),
            np.r_[self.view_mask, np.zeros(n, np.uint32)],
            np.r_[self.floor_ok, np.ones(n, bool)],
            np.r_[self.virtual, np.ones(n, bool)],
        )


def _rasterise(
    cols: _Columns,
    reached: NDArray[np.bool_],
    border: NDArray[np.bool_],
    params: SurfelNavigationParams,
    sub: int,
) -> NDArray[np.int8]:
    """The (H, W) states: reached columns free, border columns per cell, band surfels occupied
    (module docstring)."""
    data = np.full((cols.h * sub, cols.w * sub), UNKNOWN, np.int8)
    _fill_columns(data, cols.col[reached], cols.w, sub, FREE)
    floor_col = np.full(cols.w * cols.h, np.inf)
    np.minimum.at(floor_col, cols.col[reached], cols.mean[reached, 2])
    reach = params.floor_reach / cols.voxel
    floor_col = _reach_floor(floor_col.reshape(cols.h, cols.w), reach).reshape(-1)
    band_floor = floor_col[cols.col]
    z, half_z = cols.mean[:, 2], cols.half_z
    in_band = (
        np.isfinite(band_floor)
        & ~reached
        & ~cols.virtual
        & (z + half_z > band_floor + params.step_height)
        & (z - half_z <= band_floor + params.robot_height)
    )
    _resolve_border(
        data,
        np.flatnonzero(border),
        cols.col_start,
        cols.w,
        sub,
        cols.mean,
        cols.normal,
        half_z,
        _back_viewed(cols.normal, cols.view_mask),
        cols.origin_xy,
        cols.voxel,
        params.step_height,
        params.robot_height,
    )
    obstacles = np.flatnonzero(in_band)
    _mark_footprints(
        data,
        cols.covariance[obstacles],
        cols.mean[obstacles],
        cols.index[obstacles],
        cols.lo,
        cols.voxel,
        sub,
    )
    return data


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
