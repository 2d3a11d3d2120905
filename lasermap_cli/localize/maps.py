"""What the measurement models look up, precomputed once from a surfel map (paper 004, §4.2).

- `SurfelLookup` (3D plane-to-plane model): a dense voxel grid over the map's near-vertical
  surfels holding, per cell, the surfel of that voxel or else the one nearest the cell's centre
  within ``search_cells`` in the same horizontal slice (the paper's precomputed nearest
  neighbours: the robot moves in the horizontal plane). Only near-vertical surfels are kept:
  the filter estimates x, y and yaw, and floor and ceiling surfels would only measure the
  carrier's height, roll and pitch, which a walking rig changes with every step.
- `DistanceField` (2D model): the distance from each cell of a fine 2D grid to the trace of
  the near-vertical surfels within a band around the profiler's height (each surfel drawn as a
  segment of the voxel's width along the wall), for a likelihood field.
- `floor_positions`: where a robot can stand (floor surfels away from walls), for global
  localisation and recovery.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_edt

from lasermap_cli.surfels import SurfelMap

__all__ = [
    "DistanceField",
    "MapParams",
    "SurfelLookup",
    "build_distance_field",
    "build_surfel_lookup",
    "floor_positions",
]

F64 = NDArray[np.float64]
I32 = NDArray[np.int32]

# a grid of more cells than this would not fit a laptop's memory as int32 (400 MB)
MAX_CELLS = 100_000_000


@dataclass(frozen=True)
class MapParams:
    """How the lookups are built: which surfels count as walls, the search radius, the band
    and cell of the 2D field, and where the floor is relative to base_link."""

    max_normal_z: float = 0.5  # |n_z| below this: a near-vertical surfel (within 30° of vertical)
    min_planarity: float = 0.1  # lines and blobs have meaningless normals
    search_cells: int = 4  # nearest surfel within this many voxels in the slice
    band: float = 0.3  # 2D model: surfels within ± this of the profiler's height, m
    field_cell: float = 0.05  # 2D distance grid cell, m
    field_max: float = 1.0  # distances clamped here, m
    floor_below: tuple[float, float] = (0.4, 2.5)  # floor this far below base_link, m
    wall_clearance: float = 0.3  # a standing position keeps this from walls, m


@dataclass(frozen=True)
class SurfelLookup:
    """Dense voxel grid → surfel index (-1: none near); surfel mean, normal and the variance of
    its points along the normal (the surfel's thickness, paper eq. 3 flattened by eq. 4)."""

    origin: F64  # (3,) corner of cell (0, 0, 0), m
    voxel_size: float
    shape: tuple[int, int, int]
    cells: I32  # flattened (nx·ny·nz), C order
    mean: F64  # (S, 3)
    normal: F64  # (S, 3)
    normal_var: F64  # (S,) m²

    def __len__(self) -> int:
        return len(self.mean)


@dataclass(frozen=True)
class DistanceField:
    """Distance (m, clamped) from each cell of a 2D grid to the walls at one height."""

    origin: F64  # (2,) corner of cell (0, 0), m
    cell: float
    distance: NDArray[np.float32]  # (nx, ny)
    height: float  # map z of the slice, m


def _walls(surfels: SurfelMap, params: MapParams) -> NDArray[np.bool_]:
    """Near-vertical, planar surfels."""
    return (np.abs(surfels.normal[:, 2]) < params.max_normal_z) & (
        surfels.planarity >= params.min_planarity
    )


def build_surfel_lookup(surfels: SurfelMap, params: MapParams = MapParams()) -> SurfelLookup:
    """The 3D model's lookup over the near-vertical surfels of ``surfels``."""
    keep = _walls(surfels, params)
    if not np.any(keep):
        raise ValueError("the surfel map holds no near-vertical planar surfel")
    index = surfels.index[keep]
    mean = surfels.mean[keep]
    normal = surfels.normal[keep] / np.linalg.norm(surfels.normal[keep], axis=1, keepdims=True)
    cov = surfels.covariance_matrices()[keep]
    normal_var = np.einsum("si,sij,sj->s", normal, cov, normal)
    pad = params.search_cells
    lo = index.min(axis=0) - pad
    shape = tuple(int(v) for v in index.max(axis=0) - lo + 1 + pad)
    if math.prod(shape) > MAX_CELLS:
        raise ValueError(
            f"the surfel map spans {shape} voxels, more than {MAX_CELLS:,}: too large a lookup"
        )
    size = surfels.voxel_size
    origin = lo * size
    cells = _fill_cells(
        (index - lo).astype(np.int64),
        mean,
        np.asarray(origin, np.float64),
        size,
        np.asarray(shape, np.int64),
        pad,
    )
    return SurfelLookup(
        origin=np.asarray(origin, np.float64),
        voxel_size=size,
        shape=(shape[0], shape[1], shape[2]),
        cells=cells,
        mean=mean,
        normal=normal,
        normal_var=np.maximum(normal_var, 0.0),
    )


@numba.njit(cache=True)
def _fill_cells(
    ijk: NDArray[np.int64],
    mean: F64,
    origin: F64,
    size: float,
    shape: NDArray[np.int64],
    pad: int,
) -> I32:
    """Each cell: its own surfel, else the surfel nearest its centre within ``pad`` cells in
    the same z slice (-1: none)."""
    nx, ny, nz = shape[0], shape[1], shape[2]
    cells = np.full(nx * ny * nz, -1, np.int32)
    best = np.full(nx * ny * nz, np.inf)
    for s in range(len(ijk)):
        i, j, k = ijk[s, 0], ijk[s, 1], ijk[s, 2]
        for di in range(-pad, pad + 1):
            for dj in range(-pad, pad + 1):
                a, b = i + di, j + dj
                if a < 0 or b < 0 or a >= nx or b >= ny:
                    continue
                c = (a * ny + b) * nz + k
                if di == 0 and dj == 0:
                    d = -1.0  # a voxel's own surfel wins
                else:
                    cx = origin[0] + (a + 0.5) * size - mean[s, 0]
                    cy = origin[1] + (b + 0.5) * size - mean[s, 1]
                    d = cx * cx + cy * cy
                if d < best[c]:
                    best[c] = d
                    cells[c] = s
    return cells


def build_distance_field(
    surfels: SurfelMap, height: float, params: MapParams = MapParams()
) -> DistanceField:
    """The 2D model's field at map height ``height`` (the profiler's scan plane)."""
    keep = _walls(surfels, params) & (np.abs(surfels.mean[:, 2] - height) <= params.band)
    if not np.any(keep):
        raise ValueError(
            f"the surfel map holds no wall surfel within {params.band} m of z={height}"
        )
    mean = surfels.mean[keep]
    n = surfels.normal[keep]
    along = np.column_stack([-n[:, 1], n[:, 0]])
    along /= np.maximum(np.linalg.norm(along, axis=1, keepdims=True), 1e-9)
    steps = np.linspace(-0.5, 0.5, 7) * surfels.voxel_size
    trace = (mean[:, None, :2] + steps[None, :, None] * along[:, None, :]).reshape(-1, 2)
    cell = params.field_cell
    margin = params.field_max + cell
    origin = trace.min(axis=0) - margin
    shape = np.ceil((trace.max(axis=0) + margin - origin) / cell).astype(np.int64) + 1
    if int(shape[0]) * int(shape[1]) > MAX_CELLS:
        raise ValueError("the surfel map is too large for a 2D field of this cell size")
    occupied = np.zeros((int(shape[0]), int(shape[1])), bool)
    ij = np.floor((trace - origin) / cell).astype(np.int64)
    occupied[ij[:, 0], ij[:, 1]] = True
    distance = distance_transform_edt(~occupied) * cell
    return DistanceField(
        origin=origin,
        cell=cell,
        distance=np.minimum(distance, params.field_max).astype(np.float32),
        height=float(height),
    )


def floor_positions(
    surfels: SurfelMap, base_z: float, field: DistanceField, params: MapParams = MapParams()
) -> F64:
    """(F, 2) centres of floor surfels (upward, ``floor_below`` under base_link) at least
    ``wall_clearance`` from the walls of ``field``: where the carrier can stand."""
    lo, hi = params.floor_below
    z = surfels.mean[:, 2]
    up = (surfels.normal[:, 2] > 0.9) & (z <= base_z - lo) & (z >= base_z - hi)
    xy = surfels.mean[up, :2]
    ij = np.floor((xy - field.origin) / field.cell).astype(np.int64)
    inside = (
        (ij[:, 0] >= 0)
        & (ij[:, 1] >= 0)
        & (ij[:, 0] < field.distance.shape[0])
        & (ij[:, 1] < field.distance.shape[1])
    )
    clear = np.zeros(len(xy), bool)
    clear[inside] = field.distance[ij[inside, 0], ij[inside, 1]] >= params.wall_clearance
    return np.ascontiguousarray(xy[clear])
