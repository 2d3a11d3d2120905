"""`ball_pairs`: the calibration's neighbour search is exact and its order canonical."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from lasermap_cli.calibration.entropy import ball_pairs, neighbour_pairs


def _tree_pairs(
    q: np.ndarray, qt: np.ndarray, r: np.ndarray, rt: np.ndarray, radius: float, min_dt: float
) -> tuple[np.ndarray, np.ndarray]:
    found = cKDTree(q).sparse_distance_matrix(cKDTree(r), radius, output_type="ndarray")
    i, j = found["i"].astype(np.int64), found["j"].astype(np.int64)
    ok = np.abs(qt[i] - rt[j]) >= min_dt
    order = np.lexsort((j[ok], i[ok]))
    return i[ok][order], j[ok][order]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_grid_finds_exactly_the_k_d_trees_pairs(seed: int) -> None:
    rng = np.random.default_rng(seed)
    # a dense wall and a sparse room, far from the origin (map coordinates of a survey)
    wall = np.column_stack([rng.uniform(0, 4, 3000), np.full(3000, 2.0), rng.uniform(0, 3, 3000)])
    wall[:, 1] += rng.normal(0, 0.01, 3000)
    room = rng.uniform(0, 4, (2000, 3))
    xyz = np.concatenate([wall, room]) + np.array([512.3, -87.1, 3.0])
    times = rng.uniform(0, 20, len(xyz))
    q, r = rng.choice(len(xyz), 800, replace=False), rng.choice(len(xyz), 3000, replace=False)
    radius = [0.05, 0.2, 0.7][seed]
    got = ball_pairs(xyz[q], times[q], xyz[r], times[r], radius, 1.0)
    want = _tree_pairs(xyz[q], times[q], xyz[r], times[r], radius, 1.0)
    assert len(want[0]) > 100
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])


def test_no_queries_or_no_references_give_no_pairs() -> None:
    pts = np.zeros((5, 3))
    assert len(ball_pairs(pts[:0], np.zeros(0), pts, np.ones(5), 0.1, 0.0)[0]) == 0
    assert len(ball_pairs(pts, np.zeros(5), pts[:0], np.zeros(0), 0.1, 0.0)[0]) == 0


def test_the_draw_depends_on_the_seed_only_not_on_the_input_order() -> None:
    rng = np.random.default_rng(3)
    xyz = rng.uniform(0, 1, (4000, 3))
    times = rng.uniform(0, 10, 4000)
    q = np.arange(0, 4000, 7)
    ref = np.arange(4000)
    kw = {"radius": 0.1, "min_dt": 0.5, "max_neighbours": 8}
    a = neighbour_pairs(xyz, times, q, ref, rng=np.random.default_rng(5), **kw)
    shuffled = rng.permutation(ref)
    b = neighbour_pairs(xyz, times, q, shuffled, rng=np.random.default_rng(5), **kw)
    # the same candidate sets: the weights (candidates / kept) agree per query
    assert len(a[0]) == len(b[0])
    np.testing.assert_allclose(
        np.bincount(a[0], weights=a[2], minlength=4000),
        np.bincount(b[0], weights=b[2], minlength=4000),
    )
    assert np.max(np.bincount(a[0])) <= 8


def test_one_point_per_cell_is_the_first_of_the_permutation() -> None:
    from lasermap_cli.calibration.entropy import _first_per_key

    rng = np.random.default_rng(8)
    keys = rng.integers(0, 500, 20_000) * 7919
    order = rng.permutation(len(keys))
    _, first = np.unique(keys[order], return_index=True)
    np.testing.assert_array_equal(_first_per_key(keys, order), np.sort(order[first]))
    assert len(_first_per_key(keys[:0], order[:0])) == 0
