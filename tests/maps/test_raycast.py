"""Exact cell traversal against dense sampling of the segments."""

from __future__ import annotations

import numpy as np
import pytest

from lasermap_cli.maps.raycast import segment_cells, segment_cells_batched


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


def test_batches_give_the_same_cells() -> None:
    rng = np.random.default_rng(5)
    starts = rng.uniform(0, 50, (3000, 2))
    ends = starts + rng.uniform(-20, 20, (3000, 2))
    seg, cells, last = segment_cells(starts, ends)
    parts = [
        (seg_b + off, cells_b, last_b)
        for off, seg_b, cells_b, last_b in segment_cells_batched(starts, ends, max_cells=5000)
    ]
    assert len(parts) > 5
    assert np.array_equal(np.concatenate([p[0] for p in parts]), seg)
    assert np.array_equal(np.concatenate([p[1] for p in parts]), cells)
    assert np.array_equal(np.concatenate([p[2] for p in parts]), last)
