"""Navigation map of a synthetic room: walls, a table above the robot, a low box, a cable."""

from __future__ import annotations

import numpy as np
import pytest

from lasermap_cli.maps.navigation import NavigationParams, estimate_floor_height, navigation_map


def room_cloud(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    parts = []

    def plane(
        n: int, x: tuple[float, float], y: tuple[float, float], z: tuple[float, float]
    ) -> None:
        parts.append(np.column_stack([rng.uniform(*x, n), rng.uniform(*y, n), rng.uniform(*z, n)]))

    plane(200_000, (0, 6), (0, 4), (0.095, 0.105))  # floor at z = 0.1 (σ 3 mm)
    plane(100_000, (0, 6), (0, 4), (2.6, 2.6))  # ceiling
    for x in (0.0, 6.0):
        plane(20_000, (x, x), (0, 4), (0.1, 2.6))
    for y in (0.0, 4.0):
        plane(20_000, (0, 6), (y, y), (0.1, 2.6))
    plane(20_000, (1.0, 2.0), (1.0, 2.0), (1.3, 1.32))  # table top at 1.2 m above the floor
    for lx, ly in ((1.0, 1.0), (2.0, 1.0), (1.0, 2.0), (2.0, 2.0)):  # its legs
        plane(2000, (lx, lx + 0.04), (ly, ly + 0.04), (0.1, 1.3))
    plane(10_000, (4.0, 4.5), (2.5, 3.0), (0.1, 0.6))  # a box, 0.5 m high
    plane(3000, (3.0, 3.02), (0.5, 3.5), (0.1, 0.14))  # a cable, 4 cm high
    return np.vstack(parts)


@pytest.fixture(scope="module")
def nav():  # type: ignore[no-untyped-def]
    return navigation_map(
        room_cloud(), NavigationParams(resolution=0.05, robot_height=1.0, step_height=0.1)
    )


def state_at(nav, x: float, y: float) -> int:  # type: ignore[no-untyped-def]
    col = int((x - nav.origin[0]) / nav.resolution)
    row = int((y - nav.origin[1]) / nav.resolution)
    return int(nav.data[row, col])


def test_floor_height_estimated(nav) -> None:  # type: ignore[no-untyped-def]
    assert nav.floor_height == pytest.approx(0.1, abs=0.01)
    assert estimate_floor_height(room_cloud(1)) == pytest.approx(0.1, abs=0.01)


def test_states(nav) -> None:  # type: ignore[no-untyped-def]
    assert state_at(nav, 0.5, 3.5) == 0  # open floor
    assert state_at(nav, 1.5, 1.5) == 0  # under the table (top above the robot): navigable
    assert state_at(nav, 1.02, 1.02) == 100  # a table leg
    assert state_at(nav, 4.25, 2.75) == 100  # the box
    assert state_at(nav, 3.01, 2.0) == 0  # the cable is driven over
    assert state_at(nav, 0.0, 2.0) == 100 and state_at(nav, 3.0, 4.0) == 100  # walls
    assert state_at(nav, 6.3, 2.0) == -1  # outside: never seen


def test_low_robot_passes_under_a_low_table() -> None:
    xyz = room_cloud()
    high = navigation_map(
        xyz, NavigationParams(robot_height=1.5)
    )  # now the table top is in the band
    assert state_at(high, 1.5, 1.5) == 100


def test_rays_add_free_space() -> None:
    rng = np.random.default_rng(2)
    wall = np.column_stack(
        [np.full(5000, 5.0), rng.uniform(-1, 1, 5000), rng.uniform(0, 1.5, 5000)]
    )
    origins = np.tile([0.0, 0.0, 1.2], (len(wall), 1))
    without = navigation_map(wall, NavigationParams(floor_height=0.0), bounds=(-1, -2, 6, 2))
    with_rays = navigation_map(
        wall, NavigationParams(floor_height=0.0), origins=origins, bounds=(-1, -2, 6, 2)
    )
    assert state_at(without, 2.5, 0.0) == -1
    assert state_at(with_rays, 2.5, 0.0) == 0 and state_at(with_rays, 5.0, 0.0) == 100


def test_a_ray_over_a_low_wall_frees_nothing_before_it() -> None:
    """A sensor at 2 m sees the floor behind a 1.5 m partition over its top: the rays pass
    above the robot's height band until behind the partition, so the band in front of it (where
    a table could stand unseen) stays unknown; behind it, where the rays come down, is free."""
    rng = np.random.default_rng(3)
    n = 20_000
    floor_behind = np.column_stack([rng.uniform(8.0, 12.0, n), rng.uniform(-1, 1, n), np.zeros(n)])
    wall = np.column_stack([np.full(n, 4.0), rng.uniform(-1, 1, n), rng.uniform(1.2, 1.5, n)])
    xyz = np.concatenate([floor_behind, wall])
    origins = np.tile([0.0, 0.0, 2.0], (len(xyz), 1))
    params = NavigationParams(floor_height=0.0, robot_height=1.0)
    nav = navigation_map(xyz, params, origins=origins, bounds=(-1, -2, 13, 2))
    for x in (1.0, 2.5, 3.5):  # in front of the partition: the rays were above the band
        assert state_at(nav, x, 0.0) == -1, x
    # the rays to the floor at x ≥ 8 come below 1 m beyond x = 4 (2 m → 0 over 8 m or more)
    assert state_at(nav, 7.0, 0.0) == 0
    assert state_at(nav, 10.0, 0.0) == 0
