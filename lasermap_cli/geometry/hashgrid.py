"""A hash grid of cubes for exact fixed-radius searches in compiled code.

Each point gets the key of its cube of side ``cell`` (x-major, z fastest) in a grid with one
cell of margin on each side, so that the 27 cubes around any point have valid keys that never
wrap; points sorted by key put every cube's points, and each z-column of three cubes, in one
contiguous run. The refine pair search and the calibration's neighbour search scan those runs.

`dense_unique` is ``np.unique`` for keys that fit a table (voxels of a bounded grid, time
bins): linear time where ``np.unique`` sorts every point.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from lasermap_cli.geometry.bounds import column_max, column_min

__all__ = ["cell_keys", "dense_unique", "grid_keys"]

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


def dense_unique(keys: I64, size: int) -> tuple[I64, I64, I64, NDArray[np.int32]]:
    """``np.unique(keys, return_inverse=True, return_counts=True)`` for keys in ``[0, size)``,
    through a table of ``size`` entries, and that table (each key's index in the sorted
    unique keys, −1 for keys absent)."""
    table = np.full(int(size), -1, np.int32)
    table[keys] = 0
    uniq = np.flatnonzero(table == 0)
    table[uniq] = np.arange(len(uniq), dtype=np.int32)
    inverse = table[keys].astype(np.int64)
    return uniq, inverse, np.bincount(inverse, minlength=len(uniq)), table
