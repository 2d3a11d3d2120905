"""The ground constraint: a horizontal floor plane below the rig, a fixed scan every pose may link to."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["estimate_floor_height", "floor_candidates"]

F64 = NDArray[np.float64]


def floor_candidates(
    points: F64, rig_positions: F64, *, radius: float, below: float
) -> NDArray[np.bool_]:
    """Points within ``radius`` (horizontally) of the rig at their own time and at least
    ``below`` metres under it: where the floor is expected."""
    d = points[:, :2] - rig_positions[:, :2]
    near = np.einsum("ij,ij->i", d, d) <= radius * radius
    return near & (points[:, 2] <= rig_positions[:, 2] - below)


def estimate_floor_height(
    points: F64, *, bin_size: float = 0.02, min_points: int = 100
) -> float | None:
    """Height of the densest horizontal layer among floor candidates (histogram mode, then the
    median of the points within two bins of it); None when there are too few points."""
    if len(points) < min_points:
        return None
    z = points[:, 2]
    lo = float(z.min())
    bins = np.floor((z - lo) / bin_size).astype(np.int64)
    counts = np.bincount(bins)
    mode = lo + (int(np.argmax(counts)) + 0.5) * bin_size
    layer = z[np.abs(z - mode) <= 2 * bin_size]
    if len(layer) < min_points // 2:
        return None
    return float(np.median(layer))
