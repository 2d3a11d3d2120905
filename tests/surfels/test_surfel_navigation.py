"""The navigation map from surfels against the scene's true free space, and the gap test."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from lasermap_cli.errors import StageError
from lasermap_cli.io.grids import OccupancyGrid
from lasermap_cli.maps.compare import compare_grids
from lasermap_cli.maps.surfel_navigation import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    SurfelNavigationMap,
    SurfelNavigationParams,
    surfel_navigation_map,
)
from lasermap_cli.surfels import SurfelMap, build_surfel_map
from tests.surfels.synthetic import SyntheticSurvey, step_floor, true_band_grid


def grid_of(nav: SurfelNavigationMap) -> OccupancyGrid:
    return OccupancyGrid(nav.data, nav.resolution, (*nav.origin, 0.0))


def state_at(nav: SurfelNavigationMap, x: float, y: float) -> int:
    i = int(np.floor((x - nav.origin[0]) / nav.resolution))
    j = int(np.floor((y - nav.origin[1]) / nav.resolution))
    return int(nav.data[j, i])


@pytest.fixture(scope="module")
def nav(room: SyntheticSurvey, room_surfels: SurfelMap) -> SurfelNavigationMap:
    return surfel_navigation_map(room_surfels, room.trajectory.translations)


def test_agrees_with_the_true_free_space(room: SyntheticSurvey, nav: SurfelNavigationMap) -> None:
    assert nav.resolution == pytest.approx(0.05)  # finer than the 0.1 m surfels
    truth, origin = true_band_grid(
        room.scene, (9.5, -0.5, 20.5, 8.0), 0.05, room.trajectory.translations[:, :2]
    )
    result = compare_grids(grid_of(nav), OccupancyGrid(truth, 0.05, (*origin, 0.0)), tolerance=0.1)
    assert result.occupied_precision >= 0.95, result
    assert result.occupied_recall_seen >= 0.95, result
    assert result.free_recall >= 0.9, result
    assert result.free_outside <= 0.01, result  # nothing free behind walls or in the table
    assert abs(nav.floor_height) < 0.01


def test_obstacles_in_the_band_and_the_unseen_stay_unknown(nav: SurfelNavigationMap) -> None:
    assert state_at(nav, 15.0, 3.5) == OCCUPIED  # under the table top (0.72 m)
    assert state_at(nav, 18.5, 1.0) == OCCUPIED  # the 0.8 m box
    assert state_at(nav, 13.0, 3.0) == FREE
    assert state_at(nav, 15.0, 9.5) == UNKNOWN  # the corridor's far side, not in view
    assert state_at(nav, 12.0, -0.3) == UNKNOWN  # behind the south wall


def test_a_higher_robot_fits_under_nothing(room: SyntheticSurvey, room_surfels: SurfelMap) -> None:
    low = surfel_navigation_map(
        room_surfels, room.trajectory.translations, SurfelNavigationParams(robot_height=0.5)
    )
    assert state_at(low, 15.0, 3.5) != OCCUPIED  # the table top is above a 0.5 m robot
    # the 0.8 m box is not: its north side (y = 1.3) is, its unseen inside unknown
    assert OCCUPIED in {state_at(low, x, 1.3 + dy) for x in (18.3, 18.5) for dy in (-0.03, 0.03)}
    assert state_at(low, 18.5, 1.0) == UNKNOWN


@pytest.mark.parametrize(("step", "reached"), [(0.05, True), (0.25, False)])
def test_the_gap_test_stops_at_a_ledge(step: float, reached: bool) -> None:
    points, origins = step_floor(step)
    surfels = build_surfel_map(points, origins)
    params = SurfelNavigationParams(step_height=0.1)
    nav = surfel_navigation_map(surfels, np.array([[1.0, 1.0, 1.5]]), params)
    assert state_at(nav, 1.0, 1.0) == FREE
    assert (state_at(nav, 3.0, 1.0) == FREE) is reached
    higher = surfel_navigation_map(
        surfels, np.array([[1.0, 1.0, 1.5]]), replace(params, step_height=0.3)
    )
    assert state_at(higher, 3.0, 1.0) == FREE


def test_a_trajectory_off_the_map_is_an_error(room_surfels: SurfelMap) -> None:
    with pytest.raises(StageError, match="no floor surfel under the trajectory"):
        surfel_navigation_map(room_surfels, np.array([[100.0, 100.0, 1.5]]))
