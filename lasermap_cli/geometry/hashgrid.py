"""A hash grid of cubes for exact fixed-radius searches in compiled code.

Each point gets the key of its cube of side ``cell`` (x-major, z fastest) in a grid with one
cell of margin on each side, so that the 27 cubes around any point have valid keys that never
wrap; points sorted by key put every cube's points, and each z-column of three cubes, in one
contiguous run. The refine pair search and the calibration's neighbour search scan those runs.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from lasermap_cli.geometry.bounds import column_max, column_min

__all__ = ["cell_keys", "grid_keys"]

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


def cell_keys(
    points: F64, cell: float, lo: F64 | None = None, hi: F64 | None = None
) -> tuple[I64, I64]:
    """Per point the key of its cube of side ``cell``, and the grid's (ny, nz) spans. The grid
    covers ``lo``–``hi`` (default: the points' bounds); points outside it are not allowed."""
    lo = column_min(points) if lo is None else np.asarray(lo, np.float64)
    hi = column_max(points) if hi is None else np.asarray(hi, np.float64)
    span = np.floor((hi - lo) / cell).astype(np.int64) + 3
    return grid_keys(np.ascontiguousarray(points, np.float64), lo, span, cell), span[1:]


@njit(cache=True)
def grid_keys(points: F64, lo: F64, span: I64, cell: float) -> I64:
    """The keys of `cell_keys` for a grid of corner ``lo`` and shape ``span``."""
    keys = np.empty(len(points), np.int64)
    for i in range(len(points)):
        cx = np.int64((points[i, 0] - lo[0]) / cell) + 1
        cy = np.int64((points[i, 1] - lo[1]) / cell) + 1
        cz = np.int64((points[i, 2] - lo[2]) / cell) + 1
        keys[i] = (cx * span[1] + cy) * span[2] + cz
    return keys
