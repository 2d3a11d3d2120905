"""Profiler occupancy in a square room seen from a known pose (REP 117 ranges)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.records import LaserScan
from lasermap_cli.maps.occupancy import count_hits_misses, profiler_occupancy, profiler_rays
from lasermap_cli.maps.raycast import segment_cells

HALF = 3.02  # the room spans [-3.02, 3.02]² around the sensor (walls inside cells)


def room_ranges(angles: np.ndarray) -> np.ndarray:
    c, s = np.abs(np.cos(angles)), np.abs(np.sin(angles))
    with np.errstate(divide="ignore"):
        return np.minimum(HALF / np.maximum(c, 1e-12), HALF / np.maximum(s, 1e-12))


def scans(n: int = 20, *, gap: bool = False) -> list[LaserScan]:
    rng = np.random.default_rng(0)
    beams = 720
    angle_min, inc = -np.pi, 2 * np.pi / beams
    out = []
    for k in range(n):
        angles = angle_min + inc * np.arange(beams)
        r = room_ranges(angles) + rng.normal(0, 0.005, beams)
        if gap:  # an open doorway towards +x: nothing within range there
            r[np.abs(angles) < 0.1] = np.inf
        r[::97] = np.nan  # invalid returns are ignored
        out.append(
            LaserScan(
                stamp=10.0 + 0.04 * k,
                frame_id="profiler",
                angle_min=angle_min,
                angle_increment=inc,
                time_increment=0.04 / beams,
                scan_time=0.04,
                range_min=0.05,
                range_max=10.0,
                ranges=r.astype(np.float32),
            )
        )
    return out


def still(t0: float = 9.0, t1: float = 12.0) -> Trajectory:
    return Trajectory(np.array([t0, t1]), Rotation.identity(2), np.zeros((2, 3)))


def state(states: np.ndarray, origin: tuple[float, float], x: float, y: float) -> int:
    """The cell's state; outside the grid (nothing observed there) unknown."""
    row, col = int((y - origin[1]) / 0.05), int((x - origin[0]) / 0.05)
    if not (0 <= row < states.shape[0] and 0 <= col < states.shape[1]):
        return -1
    return int(states[row, col])


def test_room_walls_free_inside_unknown_outside() -> None:
    states, counts = profiler_occupancy(scans(), still(), np.eye(4), resolution=0.05)
    o = counts.origin
    assert state(states, o, 0.0, 0.0) == 0 and state(states, o, 1.5, -2.0) == 0
    for x, y in ((HALF - 0.01, 0.3), (-HALF + 0.01, -1.0), (0.7, HALF - 0.01), (2.0, -HALF + 0.01)):
        assert state(states, o, x, y) == 100, (x, y)
    assert state(states, o, HALF + 0.4, 0.0) == -1
    walls = states == 100
    assert 4 * 120 * 0.9 < walls.sum() < 4 * 120 * 1.3  # about one cell thick


def test_a_no_return_carves_nothing_by_default() -> None:
    """A dark or glass panel in the +x wall returns nothing: the wall behind it and the space
    beyond must not become free (a planner would route through)."""
    states, counts = profiler_occupancy(scans(gap=True), still(), np.eye(4), resolution=0.05)
    o = counts.origin
    assert state(states, o, 6.0, 0.0) == -1  # beyond the panel: never seen
    assert state(states, o, HALF + 0.5, 0.0) == -1
    hit = profiler_rays(scans(gap=True), still(), np.eye(4)).hit
    assert hit.all()  # only returns make rays


def test_a_no_return_is_free_up_to_the_given_range_when_asked() -> None:
    states, counts = profiler_occupancy(
        scans(gap=True), still(), np.eye(4), resolution=0.05, no_return_free=6.0
    )
    o = counts.origin
    assert state(states, o, 5.5, 0.0) == 0  # seen free through the doorway
    assert state(states, o, 8.0, 0.0) == -1  # not beyond the carving range (range_max 10)


def test_beams_outside_the_trajectory_are_dropped() -> None:
    starts = profiler_rays(scans(), still(10.0, 10.2), np.eye(4)).starts
    assert 0 < len(starts) < 20 * 720


def test_counting_walks_the_same_cells_as_the_exact_traversal() -> None:
    """The compiled cell walk against `segment_cells` (the sort-based exact traversal): the
    same hits and misses per cell for random rays, rays along a grid axis, rays from cell
    centres and rays leaving the grid; NaN rays are skipped."""
    rng = np.random.default_rng(5)
    n = 3000
    starts = rng.uniform(-1, 6, (n, 2))
    angle = rng.uniform(0, 2 * np.pi, n)
    length = rng.uniform(0, 4, n)
    ends = starts + length[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
    ends[:300, 1] = starts[:300, 1]  # along x
    ends[300:600, 0] = starts[300:600, 0]  # along y
    starts[600:900] = (np.floor(starts[600:900] / 0.1) + 0.5) * 0.1  # cell centres
    ends[900:1000] = starts[900:1000]  # zero length: the start cell is the end cell
    hit = rng.random(n) < 0.7
    bounds = (0.0, 0.0, 5.0, 4.0)
    counts = count_hits_misses(
        np.vstack([starts, [[np.nan, 1.0]]]),
        np.vstack([ends, [[1.0, 1.0]]]),
        np.append(hit, True),
        resolution=0.1,
        bounds=bounds,
    )
    rows, cols = counts.hits.shape
    seg, cells, last = segment_cells(starts / 0.1, ends / 0.1)
    inside = (cells[:, 0] >= 0) & (cells[:, 0] < cols) & (cells[:, 1] >= 0) & (cells[:, 1] < rows)
    is_hit = last & hit[seg]
    hits = np.zeros((rows, cols), np.int64)
    misses = np.zeros((rows, cols), np.int64)
    np.add.at(hits, (cells[is_hit & inside, 1], cells[is_hit & inside, 0]), 1)
    np.add.at(misses, (cells[~is_hit & inside, 1], cells[~is_hit & inside, 0]), 1)
    assert hits.sum() > 500 and misses.sum() > 10_000
    np.testing.assert_array_equal(counts.hits, hits)
    np.testing.assert_array_equal(counts.misses, misses)


def corridor_walk(seed: int, noise: float) -> tuple[list[LaserScan], Trajectory]:
    """A sensor walking 4 m along x at y = 0 between walls at y = ±1.0 (offset inside their
    cells by the seed), 0.1 m between scans: the walls 6–14 m ahead are seen only at grazing
    angles (sin θ ≤ 0.17)."""
    rng = np.random.default_rng(seed)
    wall = 1.0 + rng.uniform(0.005, 0.045)
    beams, inc = 541, np.deg2rad(270) / 540
    angle_min = -np.deg2rad(135)
    angles = angle_min + inc * np.arange(beams)
    out, xs = [], np.arange(0.0, 4.0, 0.1)
    for k, _ in enumerate(xs):
        with np.errstate(divide="ignore"):
            r = np.where(np.abs(np.sin(angles)) > 1e-9, wall / np.abs(np.sin(angles)), np.inf)
        r = np.where(r < 20.0, r + rng.normal(0, noise, beams), np.inf)
        out.append(
            LaserScan(
                stamp=float(k),
                frame_id="profiler",
                angle_min=angle_min,
                angle_increment=inc,
                time_increment=0.0,
                scan_time=0.04,
                range_min=0.05,
                range_max=30.0,
                ranges=r.astype(np.float32),
            )
        )
    times = np.arange(len(xs), dtype=float)
    poses = Trajectory(times, Rotation.identity(len(xs)), np.column_stack([xs, 0 * xs, 0 * xs]))
    return out, poses


def test_a_wall_seen_at_grazing_angles_is_kept() -> None:
    """The beams that meet a corridor wall far ahead run through the wall's own cells before
    they end: counted as misses there they erased the wall (by the old rule), so
    misses now stop a cell short of the surface along the beam. Over seeds and noise levels
    the wall is whole, one cell thick, and the corridor between stays free."""
    for seed, noise in ((0, 0.005), (1, 0.01), (2, 0.02)):
        scans_, walk = corridor_walk(seed, noise)
        for margin, expect_whole in ((None, True), (0.0, False)):
            states, counts = profiler_occupancy(
                scans_, walk, np.eye(4), resolution=0.05, surface_margin=margin
            )
            o = counts.origin
            xs = np.arange(6.025, 14.0, 0.05)
            rows = np.floor((np.array([-1.1, -1.0, 1.0, 1.1]) - o[1]) / 0.05).astype(int)
            cols = np.floor((xs - o[0]) / 0.05).astype(int)
            wall = (states[rows[2] : rows[3] + 1][:, cols] == 100).any(axis=0)
            if expect_whole:
                assert wall.mean() >= 0.97, (seed, noise, wall.mean())
                thick = (states[rows[2] - 2 : rows[3] + 3][:, cols] == 100).sum(axis=0)
                assert np.median(thick) <= 2, (seed, noise)
                inside = states[np.floor((np.array([-0.6, 0.6]) - o[1]) / 0.05).astype(int)]
                assert (inside[:, cols] == 0).mean() >= 0.99, (seed, noise)
            else:
                assert wall.mean() < 0.5, (seed, noise, wall.mean())  # the failure mode
