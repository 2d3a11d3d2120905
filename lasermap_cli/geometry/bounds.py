"""Per-column minimum and maximum of point arrays.

``points.min(axis=0)`` on a C-ordered (N, 3) array reduces across rows with a 3-element inner
loop, which numpy runs about 8× slower than reducing each contiguous column view: 0.55 s
against 0.07 s for 14.5 M points here, and a survey's export took each bound several times.
The results are the same, NaN propagation and the error on an empty array included.
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

__all__ = ["column_max", "column_min"]

T = TypeVar("T", bound=np.generic)


def column_min(points: NDArray[T]) -> NDArray[T]:
    """``points.min(axis=0)`` of a 2-D array, one column at a time."""
    a = np.asarray(points)
    return np.array([a[:, j].min() for j in range(a.shape[1])], dtype=a.dtype)


def column_max(points: NDArray[T]) -> NDArray[T]:
    """``points.max(axis=0)`` of a 2-D array, one column at a time."""
    a = np.asarray(points)
    return np.array([a[:, j].max() for j in range(a.shape[1])], dtype=a.dtype)
