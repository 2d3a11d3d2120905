"""Floor and ceiling grids of a synthetic room with a ramp, a box, a table and a soffit; the
navigation map following the ramp; the height grid files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from lasermap_cli.io.height_grids import read_height_grid, write_height_grid
from lasermap_cli.maps.floor_ceiling import FloorCeiling, FloorCeilingParams, floor_ceiling
from lasermap_cli.maps.navigation import NavigationParams, navigation_map

F64 = NDArray[np.float64]
RAMP_X0, RAMP_X1, RAMP_TOP = 4.0, 6.0, 0.4  # 11°: 2 cm rise per 5 cm cell


def ramp_z(x: F64) -> F64:
    return np.clip((x - RAMP_X0) / (RAMP_X1 - RAMP_X0), 0.0, 1.0) * RAMP_TOP


def room_cloud(seed: int = 0) -> F64:
    """8 × 4 m: a floor at z = 0 rising on a ramp (x 4…6) to a landing at 0.4 m, a ceiling at
    2.6 m with a soffit at 2.1 m over x < 1, a closed 0.6 m box and a table top at 0.75 m."""
    rng = np.random.default_rng(seed)
    parts: list[F64] = []

    def box(n: int, x: tuple[float, float], y: tuple[float, float], z: tuple[float, float]) -> F64:
        p = np.column_stack([rng.uniform(*x, n), rng.uniform(*y, n), rng.uniform(*z, n)])
        parts.append(p)
        return p

    floor = box(300_000, (0, 8), (0, 4), (0, 0))
    floor[:, 2] = ramp_z(floor[:, 0]) + rng.normal(0, 0.003, len(floor))
    inside_box = (floor[:, 0] > 1.0) & (floor[:, 0] < 1.5) & (floor[:, 1] > 1.0)
    inside_box &= floor[:, 1] < 1.5
    parts[0] = floor[~inside_box]  # the box hides the floor under it
    box(60_000, (1, 8), (0, 4), (2.6, 2.6))
    box(10_000, (0, 1), (0, 4), (2.1, 2.1))
    box(3000, (1.0, 1.5), (1.0, 1.5), (0.6, 0.6))  # box top
    for x in (1.0, 1.5):
        box(1500, (x, x), (1.0, 1.5), (0.0, 0.6))
    for y in (1.0, 1.5):
        box(1500, (1.0, 1.5), (y, y), (0.0, 0.6))
    box(5000, (2.0, 3.0), (2.5, 3.5), (0.75, 0.75))  # table top
    return np.vstack(parts)


@pytest.fixture(scope="module")
def grids() -> FloorCeiling:
    return floor_ceiling(room_cloud(), FloorCeilingParams(resolution=0.05))


def at(grid: F64, g: FloorCeiling, x: float, y: float) -> float:
    return float(grid[int((y - g.origin[1]) / g.resolution), int((x - g.origin[0]) / g.resolution)])


def test_floor_follows_the_ramp_and_skips_the_box(grids: FloorCeiling) -> None:
    assert grids.floor_height == pytest.approx(0.0, abs=0.01)
    for x in (0.5, 3.0, 4.5, 5.0, 5.5, 7.0):
        cell_centre = grids.origin[0] + (np.floor((x - grids.origin[0]) / 0.05) + 0.5) * 0.05
        expected = float(ramp_z(np.array([cell_centre]))[0])
        assert at(grids.floor, grids, x, 2.2) == pytest.approx(expected, abs=0.025), x
    assert np.isnan(at(grids.floor, grids, 1.25, 1.25))  # the box top is not floor
    assert at(grids.floor, grids, 2.5, 3.0) == pytest.approx(0.0, abs=0.015)  # under the table


def test_ceiling_is_the_lowest_surface_above_the_robot(grids: FloorCeiling) -> None:
    assert at(grids.ceiling, grids, 3.0, 1.0) == pytest.approx(2.6, abs=0.01)
    assert at(grids.ceiling, grids, 0.5, 1.0) == pytest.approx(2.1, abs=0.01)  # the soffit
    assert at(grids.ceiling, grids, 2.5, 3.0) == pytest.approx(2.6, abs=0.01)  # table below 1 m
    low = floor_ceiling(room_cloud(), FloorCeilingParams(ceiling_threshold=0.6))
    # paper 001: with a threshold under the table top, the table is ceiling (passable under)
    assert at(low.ceiling, low, 2.5, 3.0) == pytest.approx(0.75, abs=0.01)


def test_navigation_map_follows_the_ramp_when_asked() -> None:
    xyz = room_cloud()
    flat = navigation_map(xyz, NavigationParams(floor_height=0.0))
    follow = navigation_map(xyz, NavigationParams(floor_height=0.0, follow_floor=True))

    def state(nav, x: float, y: float) -> int:  # type: ignore[no-untyped-def]
        return int(nav.data[int((y - nav.origin[1]) / 0.05), int((x - nav.origin[0]) / 0.05)])

    assert state(flat, 7.0, 2.0) == 100  # the landing looks like a 0.4 m obstacle
    assert state(follow, 7.0, 2.0) == 0 and state(follow, 5.5, 2.0) == 0
    assert state(follow, 1.25, 1.25) == 100  # the box stays an obstacle
    assert state(follow, 2.5, 3.0) == 100  # a table top at 0.75 m is in a 1 m robot's band
    assert state(follow, 0.5, 2.0) == 0


def test_height_grid_round_trip(grids: FloorCeiling, tmp_path: Path) -> None:
    path = write_height_grid(tmp_path / "floor.yaml", grids.floor, grids.resolution, grids.origin)
    heights, resolution, origin = read_height_grid(path)
    assert resolution == grids.resolution and origin == pytest.approx(grids.origin)
    assert np.array_equal(np.isnan(heights), np.isnan(grids.floor))
    known = ~np.isnan(heights)
    assert np.abs(heights[known] - grids.floor[known]).max() <= 0.0005 + 1e-9
    assert (tmp_path / "floor.pgm").read_bytes().startswith(b"P5\n")
