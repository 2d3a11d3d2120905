"""Agreement of two occupancy grids: percentage difference Δ and occupied-cell IoU.

Both grids are brought onto one frame first: the *union grid* at the finer of the two
resolutions, axis-aligned in the map frame, covering both grids; each union cell takes the
value of the cell of each grid that holds its centre (nearest-neighbour resampling; a grid
rotated by its origin yaw is sampled through that rotation). Where a grid does not reach,
its value is unknown. For grids with the same resolution whose origins differ by whole cells
this is an exact re-indexing.

Occupancy values u ∈ [0, 1]: occupied (100) = 1, free (0) = 0, values 1…99 = v/100,
unknown = 0.5. The percentage difference is

    Δ = 100 · Σ_k |u_a(k) − u_b(k)| / K

over K compared cells. ``delta_percent`` compares every cell known in at least one grid
(unknown cells included, as 0.5); ``delta_known_percent`` only the cells known in both. Cells
unknown in both are never counted. IoU = |occ_a ∩ occ_b| / |occ_a ∪ occ_b| over the union grid;
``iou_occupied_tolerant`` counts an occupied cell as matched when the other grid has an
occupied cell within one cell (8-neighbourhood), the usual allowance for 1-cell shifts.

Against a reference ``b`` (ground truth), within ``tolerance`` metres: occupied *precision*
(the share of ``a``'s occupied cells with an occupied reference cell that near) and *recall*
(the share of the reference's occupied cells with an occupied cell of ``a`` that near; and the
same over the reference's cells within the tolerance of a cell ``a`` knows: walls the survey
never saw do not count against the map); *free
recall* (of the reference's free cells that ``a`` knows, the share ``a`` calls free) and *free
outside* (the share of ``a``'s free cells farther than the tolerance from any free reference
cell: free space behind walls or outside the building, a hazard for a planner).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = ["GridComparison", "GridLike", "compare_grids", "occupancy_values", "union_resample"]


class GridLike(Protocol):
    """What the comparison needs of a grid (`lasermap_cli.io.grids.OccupancyGrid` fits)."""

    @property
    def data(self) -> NDArray[np.int8]: ...

    @property
    def resolution(self) -> float: ...

    @property
    def origin(self) -> tuple[float, float, float]: ...


@dataclass(frozen=True)
class GridComparison:
    """Figures of `compare_grids` (percentages in 0…100, IoU in 0…1)."""

    delta_percent: float
    delta_known_percent: float
    iou_occupied: float
    iou_occupied_tolerant: float
    cells_compared: int
    cells_known_both: int
    occupied_a: int
    occupied_b: int
    occupied_both: int
    agreement_known_percent: float
    resolution: float
    origin: tuple[float, float]
    shape: tuple[int, int]
    unknown_included: bool = True
    tolerance: float = 0.0
    occupied_precision: float = 1.0
    occupied_recall: float = 1.0
    occupied_recall_seen: float = 1.0
    free_recall: float = 1.0
    free_outside: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["origin"] = list(self.origin)
        out["shape"] = list(self.shape)
        out["definition"] = (
            "delta = 100*sum|u_a-u_b|/K, u: occupied 1, free 0, unknown 0.5; delta_percent over "
            "cells known in at least one grid (unknown included), delta_known_percent over cells "
            "known in both; IoU of occupied cells on the union grid (nearest-neighbour resampled)"
        )
        return out


def occupancy_values(data: NDArray[Any]) -> NDArray[np.float64]:
    """u ∈ [0, 1] per cell: −1 (unknown) → 0.5, 0…100 → v/100."""
    d = np.asarray(data, np.float64)
    return np.where(d < 0, 0.5, np.clip(d, 0, 100) / 100.0)


def _sample(grid: GridLike, xy: NDArray[np.float64]) -> NDArray[np.int8]:
    """Values of ``grid`` at points ``xy`` (..., 2); −1 outside."""
    data = np.asarray(grid.data)
    h, w = data.shape
    ox, oy, yaw = (float(v) for v in grid.origin)
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = xy[..., 0] - ox, xy[..., 1] - oy
    col = np.floor((c * dx + s * dy) / grid.resolution).astype(np.int64)
    row = np.floor((-s * dx + c * dy) / grid.resolution).astype(np.int64)
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    out = np.full(xy.shape[:-1], -1, np.int8)
    out[inside] = data[row[inside], col[inside]]
    return out


def _corners(grid: GridLike) -> NDArray[np.float64]:
    h, w = np.asarray(grid.data).shape
    ox, oy, yaw = (float(v) for v in grid.origin)
    c, s = math.cos(yaw), math.sin(yaw)
    u = np.array([0.0, w, 0.0, w]) * grid.resolution
    v = np.array([0.0, 0.0, h, h]) * grid.resolution
    return np.column_stack([ox + c * u - s * v, oy + s * u + c * v])


def union_resample(
    a: GridLike, b: GridLike
) -> tuple[NDArray[np.int8], NDArray[np.int8], float, tuple[float, float]]:
    """Both grids on their union grid: (data_a, data_b, resolution, origin xy)."""
    res = float(min(a.resolution, b.resolution))
    corners = np.vstack([_corners(a), _corners(b)])
    lo = corners.min(axis=0)
    hi = corners.max(axis=0)
    # anchor the union grid on the finer grid's lattice so that grid maps exactly onto it
    fine = a if a.resolution <= b.resolution else b
    anchor = np.array([float(fine.origin[0]), float(fine.origin[1])])
    if abs(float(fine.origin[2])) < 1e-12:
        lo = anchor + np.floor((lo - anchor) / res + 1e-9) * res
    w, h = (np.ceil((hi - lo) / res - 1e-9).astype(np.int64)).tolist()
    w, h = max(w, 1), max(h, 1)
    xs = lo[0] + (np.arange(w) + 0.5) * res
    ys = lo[1] + (np.arange(h) + 0.5) * res
    xy = np.stack(np.meshgrid(xs, ys), axis=-1)
    return _sample(a, xy), _sample(b, xy), res, (float(lo[0]), float(lo[1]))


def _dilate(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    from scipy.ndimage import binary_dilation

    return np.asarray(binary_dilation(mask, structure=np.ones((3, 3), bool)), bool)


def _near(mask: NDArray[np.bool_], cells: float) -> NDArray[np.bool_]:
    """Cells within ``cells`` (Euclidean, in cells) of a cell of ``mask``."""
    from scipy.ndimage import distance_transform_edt

    if not mask.any():
        return np.zeros_like(mask)
    return np.asarray(distance_transform_edt(~mask) <= cells + 1e-9, bool)


def compare_grids(a: GridLike, b: GridLike, *, tolerance: float = 0.1) -> GridComparison:
    """Percentage difference and occupied IoU of grids ``a`` and ``b``, and ``a``'s occupied
    precision/recall and free recall/outside against ``b`` within ``tolerance`` m (see the
    module doc)."""
    da, db, res, origin = union_resample(a, b)
    ua, ub = occupancy_values(da), occupancy_values(db)
    known_a, known_b = da >= 0, db >= 0
    either = known_a | known_b
    both = known_a & known_b
    diff = np.abs(ua - ub)
    k_either = int(either.sum())
    k_both = int(both.sum())
    occ_a, occ_b = da == 100, db == 100
    inter = int((occ_a & occ_b).sum())
    union = int((occ_a | occ_b).sum())
    matched_a = int((occ_a & _dilate(occ_b)).sum())
    matched_b = int((occ_b & _dilate(occ_a)).sum())
    n_a, n_b = int(occ_a.sum()), int(occ_b.sum())
    # tolerant IoU: matched cells count once per grid, averaged over the two grids
    tol_inter = 0.5 * (matched_a + matched_b)
    tol_union = n_a + n_b - tol_inter
    cells = tolerance / res
    free_a, free_b = da == 0, db == 0
    seen = _near(known_a, cells)  # the reference's cells ``a`` observed (within the tolerance)
    n_free_a, n_free_b_seen = int(free_a.sum()), int((free_b & known_a).sum())
    ratios = {
        "occupied_precision": (int((occ_a & _near(occ_b, cells)).sum()), n_a, 1.0),
        "occupied_recall": (int((occ_b & _near(occ_a, cells)).sum()), n_b, 1.0),
        "occupied_recall_seen": (
            int((occ_b & seen & _near(occ_a, cells)).sum()),
            int((occ_b & seen).sum()),
            1.0,
        ),
        "free_recall": (int((free_b & free_a).sum()), n_free_b_seen, 1.0),
        "free_outside": (int((free_a & ~_near(free_b, cells)).sum()), n_free_a, 0.0),
    }
    shares = {k: num / den if den else empty for k, (num, den, empty) in ratios.items()}
    state_a = np.where(occ_a, 2, np.where(known_a, 1, 0))
    state_b = np.where(occ_b, 2, np.where(known_b, 1, 0))
    return GridComparison(
        delta_percent=100.0 * float(diff[either].sum()) / k_either if k_either else 0.0,
        delta_known_percent=100.0 * float(diff[both].sum()) / k_both if k_both else 0.0,
        iou_occupied=inter / union if union else 1.0,
        iou_occupied_tolerant=tol_inter / tol_union if tol_union > 0 else 1.0,
        cells_compared=k_either,
        cells_known_both=k_both,
        occupied_a=n_a,
        occupied_b=n_b,
        occupied_both=inter,
        agreement_known_percent=(
            100.0 * float((state_a == state_b)[both].sum()) / k_both if k_both else 100.0
        ),
        resolution=res,
        origin=origin,
        shape=(int(da.shape[0]), int(da.shape[1])),
        tolerance=float(tolerance),
        occupied_precision=shares["occupied_precision"],
        occupied_recall=shares["occupied_recall"],
        occupied_recall_seen=shares["occupied_recall_seen"],
        free_recall=shares["free_recall"],
        free_outside=shares["free_outside"],
    )
