"""Exact cell traversal against dense sampling of the segments."""

from __future__ import annotations

import numpy as np
import pytest

from lasermap_cli.maps.raycast import (
    cells_bound_2d,
    cells_bound_3d,
    segment_cells,
    walk_cells_2d,
    walk_cells_3d,
)


def sampled_cells(start: np.ndarray, end: np.ndarray) -> list[tuple[int, ...]]:
    t = np.linspace(0.0, 1.0, 100_001)
    cells = np.floor(start + (end - start) * t[:, None]).astype(np.int64)
    keep = np.r_[True, np.any(cells[1:] != cells[:-1], axis=1)]
    return [tuple(c) for c in cells[keep]]


@pytest.mark.parametrize("dims", [2, 3])
def test_cells_match_dense_sampling(dims: int) -> None:
    rng = np.random.default_rng(dims)
    starts = rng.uniform(-6, 6, (120, dims))
    ends = rng.uniform(-6, 6, (120, dims))
    starts[0] = ends[0]  # zero length: the one cell
    starts[1], ends[1] = np.full(dims, 0.5), np.r_[3.0, np.full(dims - 1, 0.5)]  # ends on a line
    seg, cells, last = segment_cells(starts, ends)
    for i in range(len(starts)):
        mine = [tuple(c) for c in cells[seg == i]]
        assert mine == sampled_cells(starts[i], ends[i]), i
        assert last[seg == i].tolist() == [False] * (len(mine) - 1) + [True]


def test_axis_aligned_and_diagonal_counts() -> None:
    _, cells, _ = segment_cells(np.array([[0.5, 0.5]]), np.array([[10.5, 0.5]]))
    assert cells[:, 0].tolist() == list(range(11)) and set(cells[:, 1]) == {0}
    _, cells, _ = segment_cells(np.array([[0.2, 0.3]]), np.array([[5.7, 5.9]]))
    assert len(cells) == 11  # 5 x-lines + 5 y-lines crossed + the start cell


@pytest.mark.parametrize("dims", [2, 3])
def test_the_compiled_walks_visit_the_same_cells(dims: int) -> None:
    """`walk_cells_2d` / `walk_cells_3d` (one segment at a time, compiled) against the exact
    sort-based traversal, for random segments, axis-aligned ones and a zero-length one."""
    rng = np.random.default_rng(10 + dims)
    starts = rng.uniform(-8, 8, (400, dims))
    ends = starts + rng.uniform(-12, 12, (400, dims))
    ends[:50, 1] = starts[:50, 1]  # along the grid planes
    ends[50] = starts[50]
    seg, cells, _ = segment_cells(starts, ends)
    bound = (cells_bound_2d if dims == 2 else cells_bound_3d)(starts, ends)
    buffer = np.empty((bound, dims), np.int64)
    for i in range(len(starts)):
        if dims == 2:
            n = walk_cells_2d(*starts[i], *ends[i], buffer)
        else:
            n = walk_cells_3d(*starts[i], *ends[i], buffer)
        assert np.array_equal(buffer[:n], cells[seg == i]), i
