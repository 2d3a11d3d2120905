"""3D occupancy by ray casting: free / occupied / unknown voxels of a survey (paper 000's
OctoMap inverse sensor model, on a dense grid).

Every point is one ray from the sensor's position at the point's time to the point. The
voxels the ray passes (Amanatides & Woo, one voxel at a time, compiled) count a *miss* up to
``free_margin`` m short of the point (a grazing beam passes through the cells just in front of
the surface it hits: they are not free space), the voxel holding the point a *hit*. A ray
longer than ``max_range`` is cut there and ends without a hit (nothing is known to lie there).

A voxel's log-odds is OctoMap's sum ``hits·l_hit + misses·l_miss`` (default p_hit = 0.7,
p_miss = 0.4). Summed counts do not depend on the order of the rays (OctoMap's clamping
does), so chunks of the cloud are added one after the other and the result is the same for
any chunk size. Occupied: log-odds ≥ 0 with at least one hit; free: below 0; unknown: never
touched. The grid is dense over the given bounds (uint16 counts, 4 bytes a voxel, saturating):
a 48 × 24 × 6 m floor at 0.1 m is 6.9 M voxels, 28 MB.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from lasermap_cli.maps.raycast import cells_bound_3d, walk_cells_3d

__all__ = [
    "FREE",
    "OCCUPIED",
    "UNKNOWN",
    "Occupancy3dParams",
    "VoxelAccumulator",
    "VoxelGrid",
    "voxel_agreement",
]

F64 = NDArray[np.float64]
UNKNOWN, FREE, OCCUPIED = -1, 0, 1
_COUNT_MAX = np.iinfo(np.uint16).max


@dataclass(frozen=True)
class Occupancy3dParams:
    """Voxel edge (m), the longest ray (m), how far short of its point a ray stops freeing
    (m), and the log-odds of a hit and of a miss (OctoMap's defaults, p = 0.7 and 0.4)."""

    resolution: float = 0.1
    max_range: float = 30.0
    free_margin: float = 0.1
    l_hit: float = math.log(0.7 / 0.3)
    l_miss: float = math.log(0.4 / 0.6)


@dataclass(frozen=True)
class VoxelGrid:
    """(NX, NY, NZ) int8 states (−1 unknown, 0 free, 1 occupied) and float32 log-odds; voxel
    (i, j, k) spans ``origin + (i, j, k)·resolution`` to one voxel beyond."""

    state: NDArray[np.int8]
    log_odds: NDArray[np.float32]
    resolution: float
    origin: tuple[float, float, float]

    def centres(self, mask: NDArray[np.bool_]) -> F64:
        """(K, 3) centres of the voxels where ``mask`` (shaped like ``state``) holds."""
        ijk = np.argwhere(mask).astype(np.float64)
        return np.asarray(np.array(self.origin) + (ijk + 0.5) * self.resolution, np.float64)

    def index(self, xyz: F64) -> NDArray[np.int64]:
        """(N, 3) voxel indices of points (may lie outside the grid)."""
        rel = (np.asarray(xyz, np.float64).reshape(-1, 3) - np.array(self.origin)) / self.resolution
        return np.floor(rel).astype(np.int64)

    def counts(self) -> dict[str, int]:
        return {
            "voxels": int(self.state.size),
            "occupied": int((self.state == OCCUPIED).sum()),
            "free": int((self.state == FREE).sum()),
            "unknown": int((self.state == UNKNOWN).sum()),
        }


class VoxelAccumulator:
    """Hit and miss counts over a dense grid covering ``lo`` … ``hi`` (m); rays are added in
    chunks (`add`) and classified at the end (`grid`)."""

    def __init__(self, lo: F64, hi: F64, params: Occupancy3dParams = Occupancy3dParams()) -> None:
        self.params = params
        res = float(params.resolution)
        self.origin = np.floor(np.asarray(lo, np.float64) / res) * res
        self.shape = tuple(
            int(v) for v in np.ceil((np.asarray(hi, np.float64) - self.origin) / res) + 1
        )
        self.hits = np.zeros(self.shape, np.uint16)
        self.misses = np.zeros(self.shape, np.uint16)
        self.rays = 0

    @staticmethod
    def voxels_for(lo: F64, hi: F64, resolution: float) -> int:
        """How many voxels a grid over ``lo`` … ``hi`` holds (to refuse one too big first)."""
        n = np.ceil((np.asarray(hi, np.float64) - np.asarray(lo, np.float64)) / resolution) + 2
        return int(np.prod(np.maximum(n, 1)))

    def add(self, points: F64, origins: F64) -> None:
        """Cast the rays ``origins[i] → points[i]`` ((N, 3) each, map frame)."""
        res = float(self.params.resolution)
        g0 = (np.asarray(origins, np.float64).reshape(-1, 3) - self.origin) / res
        g1 = (np.asarray(points, np.float64).reshape(-1, 3) - self.origin) / res
        # a ray longer than max_range is cut there: it ends in open space, unseen (no hit)
        d = g1 - g0
        length = np.sqrt((d * d).sum(axis=1))
        max_range = self.params.max_range / res
        hit = length <= max_range
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = np.where(hit, 1.0, max_range / length)
        _cast(
            g0, g0 + d * scale[:, None], hit, self.params.free_margin / res, self.hits, self.misses
        )
        self.rays += len(g0)

    def grid(self) -> VoxelGrid:
        """The states from the counts (see the module docstring)."""
        hits = self.hits.astype(np.float32)
        misses = self.misses.astype(np.float32)
        log_odds = hits * np.float32(self.params.l_hit) + misses * np.float32(self.params.l_miss)
        state = np.full(self.shape, UNKNOWN, np.int8)
        state[(hits + misses) > 0] = FREE
        state[(hits > 0) & (log_odds >= 0)] = OCCUPIED
        return VoxelGrid(
            state=state,
            log_odds=log_odds,
            resolution=float(self.params.resolution),
            origin=(float(self.origin[0]), float(self.origin[1]), float(self.origin[2])),
        )


@njit(cache=True, nogil=True)
def _bump(counts: NDArray[np.uint16], i: int, j: int, k: int) -> None:
    nx, ny, nz = counts.shape
    if 0 <= i < nx and 0 <= j < ny and 0 <= k < nz and counts[i, j, k] < _COUNT_MAX:
        counts[i, j, k] += 1


@njit(cache=True, nogil=True)
def _cast(
    g0: F64,
    g1: F64,
    hit: NDArray[np.bool_],
    margin: float,
    hits: NDArray[np.uint16],
    misses: NDArray[np.uint16],
) -> None:
    """Every ray (voxel units) walked voxel by voxel (`walk_cells_3d`): a ray that ``hit``
    counts misses in the voxels it enters before ``length − margin`` and a hit in its end
    voxel; a ray cut at the maximum range counts misses to its end."""
    cells = np.empty((cells_bound_3d(g0, g1), 3), np.int64)
    for r in range(len(g0)):
        x0, y0, z0 = g0[r, 0], g0[r, 1], g0[r, 2]
        dx, dy, dz = g1[r, 0] - x0, g1[r, 1] - y0, g1[r, 2] - z0
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        if not (math.isfinite(length) and math.isfinite(x0 + y0 + z0)) or length <= 0.0:
            continue
        n = walk_cells_3d(x0, y0, z0, g1[r, 0], g1[r, 1], g1[r, 2], cells)
        if n == 0:
            continue
        stop = n  # a cut ray: every voxel it passes is seen free
        if hit[r]:
            t_stop = (length - margin) / length
            stop = n - 1 if t_stop > 0.0 else 0
            if t_stop > 0.0:  # misses up to the voxel holding the stop point (entered before)
                sx = math.floor(x0 + dx * t_stop)
                sy = math.floor(y0 + dy * t_stop)
                sz = math.floor(z0 + dz * t_stop)
                for k in range(n - 1, -1, -1):
                    if cells[k, 0] == sx and cells[k, 1] == sy and cells[k, 2] == sz:
                        stop = min(k + 1, n - 1)
                        break
            _bump(hits, cells[n - 1, 0], cells[n - 1, 1], cells[n - 1, 2])
        for k in range(stop):
            _bump(misses, cells[k, 0], cells[k, 1], cells[k, 2])


def voxel_agreement(
    grid: VoxelGrid, surface: F64, *, tolerance_voxels: int = 1, interior: float = 0.02
) -> dict[str, float]:
    """A voxel grid against a true scene sampled as surface points ``surface`` (N, 3).

    *Occupied precision*: the share of occupied voxels within ``tolerance_voxels`` (chessboard)
    of a voxel holding the surface; *occupied recall*: the share of the observed (known)
    surface voxels with an occupied voxel that near; *free precision*: the share of free voxels
    that hold no surface farther than ``interior`` m inside them (a surface on a voxel's face
    belongs to both sides); *agreement*: the share of known voxels that are right by these two
    tests. Why: the grid's classes must agree with the scene where it claims to know it."""
    from scipy.ndimage import binary_dilation

    shape = grid.state.shape

    def voxel_mask(ijk: NDArray[np.int64]) -> NDArray[np.bool_]:
        mask = np.zeros(shape, bool)
        ok = np.all((ijk >= 0) & (ijk < np.array(shape)), axis=1)
        mask[tuple(ijk[ok].T)] = True
        return mask

    surf = voxel_mask(grid.index(surface))
    lo_i, hi_i = grid.index(surface - interior), grid.index(surface + interior)
    inside = voxel_mask(lo_i[np.all(lo_i == hi_i, axis=1)])
    size = 2 * int(tolerance_voxels) + 1
    near_surface = binary_dilation(surf, structure=np.ones((size,) * 3, bool))
    occ, free, known = grid.state == OCCUPIED, grid.state == FREE, grid.state != UNKNOWN
    near_occ = binary_dilation(occ, structure=np.ones((size,) * 3, bool))
    n_occ, n_free = int(occ.sum()), int(free.sum())
    occ_ok = int((occ & near_surface).sum())
    free_ok = int((free & ~inside).sum())
    seen = surf & known
    return {
        "occupied_precision": occ_ok / n_occ if n_occ else 1.0,
        "occupied_recall": int((seen & near_occ).sum()) / max(int(seen.sum()), 1),
        "free_precision": free_ok / n_free if n_free else 1.0,
        "agreement": (occ_ok + free_ok) / max(n_occ + n_free, 1),
        "voxels_occupied": float(n_occ),
        "voxels_free": float(n_free),
        "surface_voxels_seen": float(seen.sum()),
    }
