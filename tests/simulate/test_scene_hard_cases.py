"""The hard-case scene: each case is built, beams meet it as its material says (glass returns
nothing), and the band truth marks it occupied; off, the building is the old one."""

from __future__ import annotations

import numpy as np
import pytest

from lasermap_cli.io.grids import OccupancyGrid
from lasermap_cli.simulate.config import preset_config
from lasermap_cli.simulate.scene import GLASS, Scene, building_floor

WALK = np.array([[34.2, 10.4], [36.2, 13.6]])  # on the atrium lap


@pytest.fixture(scope="module")
def hard() -> Scene:
    return building_floor(hard_cases=True)


@pytest.fixture(scope="module")
def truth(hard: Scene) -> OccupancyGrid:
    return hard.band_truth((-1.0, -1.0), (49.0, 25.0), 0.05, 0.1, 1.0, WALK)


def first_hit(
    scene: Scene, origin: tuple[float, float, float], direction: tuple[float, float, float]
) -> float:
    d = np.asarray(direction, np.float64)
    hits = scene.cast(np.array([origin]), np.array([d / np.linalg.norm(d)]), with_people=False)
    return float(hits.range[0])


def cell(grid: OccupancyGrid, x: float, y: float) -> int:
    row, col = grid.world_to_cell(np.array([[x, y]]))[0]
    return int(grid.data[row, col])


def test_off_by_default_keeps_the_building() -> None:
    plain, hard = building_floor(), building_floor(hard_cases=True)
    assert not (plain.wall_material == GLASS).any()
    assert len(hard.wall_a) > len(plain.wall_a) and len(hard.cyl_center) > len(plain.cyl_center)
    assert preset_config("sample").hard_cases is False


def test_partition_below_the_ceiling_is_passed_over(hard: Scene) -> None:
    # from x = 38 towards +x: the 2.2 m partition at x = 41 at 1 m, the far wall above it
    assert first_hit(hard, (38.0, 5.5, 1.0), (1, 0, 0)) == pytest.approx(3.0, abs=1e-6)
    assert first_hit(hard, (38.0, 5.5, 2.5), (1, 0, 0)) > 4.0
    assert first_hit(hard, (45.0, 13.0, 1.0), (0, 1, 0)) == pytest.approx(1.5, abs=1e-6)
    assert first_hit(hard, (45.0, 13.0, 1.5), (0, 1, 0)) > 3.0  # over the 1.2 m one


def test_glass_returns_nothing_but_is_an_obstacle(hard: Scene, truth: OccupancyGrid) -> None:
    plain = building_floor()
    # the atrium panel at y = 19.5: the beam goes on to the north wall
    assert first_hit(hard, (32.0, 14.0, 1.5), (0, 1, 0)) == pytest.approx(10.0, abs=1e-6)
    assert first_hit(plain, (32.0, 14.0, 1.5), (0, 1, 0)) == pytest.approx(10.0, abs=1e-6)
    assert cell(truth, 32.0, 19.5) == 100 and cell(truth, 32.0, 19.0) == 0


def test_railing_bars_and_handrail(hard: Scene, truth: OccupancyGrid) -> None:
    assert first_hit(hard, (36.0, 16.0, 0.5), (0, 1, 0)) == pytest.approx(0.99, abs=1e-6)
    assert first_hit(hard, (36.07, 16.0, 0.5), (0, 1, 0)) > 5.0  # between two bars
    assert first_hit(hard, (36.07, 16.0, 0.975), (0, 1, 0)) == pytest.approx(0.975, abs=1e-6)
    assert first_hit(hard, (36.07, 16.0, 1.5), (0, 1, 0)) > 5.0  # above it
    assert cell(truth, 38.0, 17.0) == 100 and cell(truth, 36.07, 17.0) == 100


def test_open_doors_stand_in_the_rooms(hard: Scene, truth: OccupancyGrid) -> None:
    plain = building_floor()
    # the leaf hinged at (25.5, 7) swung 100° stands about x = 25.58, y 6.1 … 7
    leaf_x = 25.5 - 0.45 * np.cos(np.deg2rad(100.0))
    assert first_hit(hard, (24.0, 6.6, 1.0), (1, 0, 0)) == pytest.approx(leaf_x - 24.0, abs=0.03)
    assert first_hit(plain, (24.0, 6.6, 1.0), (1, 0, 0)) > 4.0
    assert cell(truth, leaf_x, 6.6) == 100
    # the partition door: its leaf hinged at (41, 8) swung 70° into x > 41
    assert (
        cell(truth, 41.0 + 0.3 * np.cos(np.deg2rad(70)), 8.0 - 0.3 * np.sin(np.deg2rad(70))) == 100
    )


def test_walks_stay_clear_of_the_hard_cases(hard: Scene, truth: OccupancyGrid) -> None:
    from scipy.ndimage import binary_dilation

    from lasermap_cli.simulate.motion import ROUTES, smooth_route

    old = building_floor().band_truth((-1.0, -1.0), (49.0, 25.0), 0.05, 0.1, 1.0, WALK)
    added = (truth.data == 100) & (old.data != 100)
    near = binary_dilation(added, iterations=6)  # within 0.3 m of a hard case
    for name, route in ROUTES.items():
        path = smooth_route(route)
        points, _ = path.at(np.linspace(0.0, path.length, 4000))
        cells = truth.world_to_cell(points)
        assert not near[cells[:, 0], cells[:, 1]].any(), name


def test_band_truth(hard: Scene, truth: OccupancyGrid) -> None:
    assert cell(truth, 41.0, 6.0) == 100  # partition
    assert cell(truth, 41.0, 7.5) == 0  # its door opening
    # a pillar's surface (r = 0.3 m: x = 34.3 lies on a cell edge)
    assert 100 in (cell(truth, 34.27, 12.0), cell(truth, 34.32, 12.0))
    assert cell(truth, 34.0, 12.0) == -1  # and its inside: not reachable
    assert cell(truth, 36.0, 12.0) == 0  # open atrium floor
    assert cell(truth, 37.0, 3.0) == 100  # a table top at 0.72 m is in a 1 m band
    assert cell(truth, 48.5, 12.0) == -1  # outside the building: never reachable
    assert cell(truth, 6.0, 18.0) == -1  # the glass closes that room's only door
    assert cell(truth, 6.0, 16.5) == 0
