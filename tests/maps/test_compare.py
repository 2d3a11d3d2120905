"""Grid comparison: Δ and IoU on hand-made grids, frames, resolutions."""

from __future__ import annotations

import numpy as np
import pytest

from lasermap_cli.io.grids import OccupancyGrid
from lasermap_cli.maps.compare import compare_grids, occupancy_values


def grid(
    data: list[list[int]], res: float = 0.1, origin: tuple[float, float] = (0.0, 0.0)
) -> OccupancyGrid:
    return OccupancyGrid(np.array(data, np.int8), res, (*origin, 0.0))


def test_identical_grids() -> None:
    g = grid([[0, 100, -1], [0, 0, 100]])
    r = compare_grids(g, g)
    assert r.delta_percent == 0.0 and r.iou_occupied == 1.0
    assert r.cells_compared == 5 and r.cells_known_both == 5


def test_hand_computed_delta_and_iou() -> None:
    a = grid([[0, 100, 100, -1]])
    b = grid([[0, 100, 0, 0]])
    r = compare_grids(a, b)
    # |0-0| + |1-1| + |1-0| + |0.5-0| over 4 cells known in either grid
    assert r.delta_percent == pytest.approx(100 * 1.5 / 4)
    assert r.delta_known_percent == pytest.approx(100 * 1.0 / 3)
    assert r.iou_occupied == pytest.approx(1 / 2)
    assert occupancy_values(np.array([-1, 0, 50, 100])).tolist() == [0.5, 0.0, 0.5, 1.0]


def test_shifted_origin_is_reindexed_exactly() -> None:
    rng = np.random.default_rng(0)
    data = rng.choice([-1, 0, 100], (40, 30)).astype(np.int8)
    a = OccupancyGrid(data, 0.05, (1.0, 2.0, 0.0))
    big = np.full((60, 50), -1, np.int8)
    big[7:47, 11:41] = data  # the same map inside a larger canvas, origin 11 × 7 cells lower
    b = OccupancyGrid(big, 0.05, (1.0 - 11 * 0.05, 2.0 - 7 * 0.05, 0.0))
    r = compare_grids(a, b)
    assert r.delta_percent == pytest.approx(0.0, abs=1e-12) and r.iou_occupied == 1.0


def test_different_resolution_resampled_by_nearest_neighbour() -> None:
    coarse = OccupancyGrid(np.array([[0, 100], [100, 0]], np.int8), 0.2, (0.0, 0.0, 0.0))
    fine = OccupancyGrid(np.kron(coarse.data, np.ones((2, 2), np.int8)), 0.1, (0.0, 0.0, 0.0))
    r = compare_grids(coarse, fine)
    assert r.resolution == 0.1 and r.shape == (4, 4)
    assert r.delta_percent == 0.0 and r.iou_occupied == 1.0


def test_one_cell_shift_tolerant_iou() -> None:
    a = np.zeros((20, 20), np.int8)
    a[10, :] = 100
    b = np.zeros((20, 20), np.int8)
    b[11, :] = 100
    r = compare_grids(grid(a.tolist()), grid(b.tolist()))
    assert r.iou_occupied == 0.0 and r.iou_occupied_tolerant == 1.0


def test_precision_recall_and_free_space_outside_the_reference() -> None:
    """A reference room (walls occupied, inside free, outside unknown) against an estimate with
    one wall shifted by a cell, a missing wall and free space carved through the far wall."""
    truth = np.full((40, 40), -1, np.int8)
    truth[5:35, 5:35] = 0
    truth[5, 5:35] = truth[34, 5:35] = truth[5:35, 5] = truth[5:35, 34] = 100
    estimate = truth.copy()
    estimate[5, 5:35] = 0  # the south wall moved north by one cell
    estimate[6, 5:35] = 100
    estimate[5:35, 5] = 0  # the west wall missing (seen as free)
    estimate[10:20, 34:40] = 0  # free through the east wall and beyond
    r = compare_grids(grid(estimate.tolist()), grid(truth.tolist()), tolerance=0.1)
    assert r.tolerance == 0.1
    # 0.1 m is one cell of 0.1 m: the shifted wall matches, the missing one does not
    assert r.occupied_precision == pytest.approx(1.0)
    # missing: the west wall but its two cells next to a remaining wall, and the east wall's
    # carved stretch but its two ends
    missing = (30 - 2) + (10 - 2)
    assert r.occupied_recall == pytest.approx(1 - missing / int((truth == 100).sum()))
    # farther than one cell from the reference's free cells: beyond the east wall, and three
    # corner cells of the moved and missing walls (diagonal: √2 cells from the inside)
    beyond = int((estimate[10:20, 35:40] == 0).sum()) + 3
    assert r.free_outside == pytest.approx(beyond / int((estimate == 0).sum()))
    assert r.free_recall == pytest.approx(1 - 28 / 28**2)  # the moved wall covers a free row


def test_walls_the_map_never_saw_do_not_count_against_its_seen_recall() -> None:
    truth = np.zeros((20, 40), np.int8)
    truth[:, 10] = truth[:, 30] = 100  # two walls; the map saw only the first's side
    estimate = np.full((20, 40), -1, np.int8)
    estimate[:, :10] = 0
    estimate[:, 10] = 100
    r = compare_grids(grid(estimate.tolist()), grid(truth.tolist()), tolerance=0.1)
    assert r.occupied_recall == pytest.approx(0.5)
    assert r.occupied_recall_seen == pytest.approx(1.0)
