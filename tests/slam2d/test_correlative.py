"""The correlative scan-to-map search: exact branch and bound, relocalisation, the verdict."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from lasermap_cli.slam2d import Slam2dTrackingError, check_tracking
from lasermap_cli.slam2d.correlative import FreeRays, ScoreMap, correlative_search
from lasermap_cli.slam2d.slam import Slam2dParams, run_slam2d
from lasermap_cli.slam2d.tsd_grid import TsdGrid
from tests.slam2d.walls import cast, loop_path, make_scans, room_walls

_ANGLES = np.linspace(-math.radians(135), math.radians(135), 541)


def _scan_points(pose: np.ndarray, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    r = cast(room_walls(), pose[:2], pose[2] + _ANGLES, 20.0)
    r = r + np.random.default_rng(seed).normal(0, 0.01, len(r)) * np.isfinite(r)
    v = np.isfinite(r)
    return np.column_stack([r[v] * np.cos(_ANGLES[v]), r[v] * np.sin(_ANGLES[v])]), r


def _map_at(pose: np.ndarray) -> tuple[TsdGrid, FreeRays]:
    grid = TsdGrid(0.05, 0.1)
    _, r = _scan_points(pose)
    v = np.isfinite(r)
    grid.integrate(
        pose[:2], float(pose[2]), _ANGLES[0], _ANGLES[1] - _ANGLES[0], np.where(v, r, 0), v
    )
    return grid, FreeRays(pose, _ANGLES[v], r[v])


def test_finds_a_pose_a_metre_and_thirty_degrees_off() -> None:
    grid, free = _map_at(np.array([3.0, 4.0, 0.3]))
    truth = np.array([3.8, 3.5, 0.3 + math.radians(30)])
    pts, _ = _scan_points(truth, seed=1)
    m = correlative_search(
        ScoreMap.of_grid(grid, free=[free]), pts, np.array([3.0, 4.0, 0.3]),
        window_xy=1.5, window_yaw=math.radians(45),
    )  # fmt: skip
    assert m is not None
    assert np.hypot(*(m.pose[:2] - truth[:2])) <= 0.05
    assert abs(m.pose[2] - truth[2]) <= 2 * m.step


def test_branch_and_bound_returns_the_exhaustive_optimum() -> None:
    """Pruning by the max-pooled bounds never loses the best full-resolution candidate."""
    grid, free = _map_at(np.array([3.0, 4.0, 0.3]))
    scores = ScoreMap.of_grid(grid, free=[free])
    centre = np.array([3.3, 3.8, 0.45])
    pts, _ = _scan_points(np.array([3.4, 3.7, 0.5]), seed=2)
    pts = pts[::8]
    m = correlative_search(
        scores, pts, centre, window_xy=0.3, window_yaw=math.radians(6), max_points=len(pts),
        penalty_xy=1e9, penalty_yaw=1e9,
    )  # fmt: skip
    assert m is not None
    # the exhaustive search over the same candidates (no penalty)
    level = scores.level(0)
    c = grid.cell_size
    reach = max(float(np.quantile(np.hypot(*pts.T), 0.9)), 4 * c)
    step = math.acos(1.0 - c * c / (2.0 * reach * reach))
    n = math.ceil(math.radians(6) / step)
    w = math.ceil(0.3 / c)
    best = -np.inf
    for k in range(-n, n + 1):
        a = centre[2] + k * step
        x = centre[0] + math.cos(a) * pts[:, 0] - math.sin(a) * pts[:, 1]
        y = centre[1] + math.sin(a) * pts[:, 0] + math.cos(a) * pts[:, 1]
        cx = np.floor(x / c).astype(int) - grid.gx0
        cy = np.floor(y / c).astype(int) - grid.gy0
        for dx in range(-w, w + 1):
            for dy in range(-w, w + 1):
                i, j = cy + dy, cx + dx
                ok = (i >= 0) & (i < level.shape[0]) & (j >= 0) & (j < level.shape[1])
                best = max(best, float(level[i[ok], j[ok]].sum()) / len(pts))
    assert m.score == pytest.approx(best, abs=1e-6)


def test_keyframe_log_with_big_steps_tracks() -> None:
    """Scans 0.6 m and up to ~20° apart at 1 Hz (a keyframe log like Intel's): constant
    velocity is no prediction, the search finds every scan."""
    t, truth = loop_path(40.0, 1.0, speed=0.6)
    scans = make_scans(room_walls(), t, truth)
    res = run_slam2d(scans, Slam2dParams(), initial_pose=truth[0])
    ate = float(np.sqrt(np.mean(np.sum((res.poses[:, :2] - truth[:, :2]) ** 2, axis=1))))
    assert res.unmatched == 0 and res.verdict == ""
    assert ate < 0.03
    assert check_tracking(res) is res


def test_a_lost_track_fails_with_one_line_and_maps_anew() -> None:
    t, truth = loop_path(12.0, 25.0)
    scans = make_scans(room_walls(), t, truth)
    # from scan 200 on the profiler sees another place (short segments strewn about, no
    # room): nothing matches the map any more
    rng = np.random.default_rng(3)
    start = rng.uniform([-2.0, -2.0], [14.0, 10.0], (80, 2))
    a = rng.uniform(0, np.pi, 80)
    clutter = np.column_stack([start, start + 0.4 * np.column_stack([np.cos(a), np.sin(a)])])
    moved = make_scans(clutter, t, truth, seed=5)
    params = Slam2dParams()
    res = run_slam2d(scans[:200] + moved[200:], params, initial_pose=truth[0])
    lost = res.unmatched_stretches[0]
    assert len(res.unmatched_stretches) == 1 and lost.first == 200
    # after restart_after_s without a match the new place is mapped in a fresh submap
    assert res.restarts == 1
    assert lost.end - lost.start == pytest.approx(params.restart_after_s, abs=0.05)
    assert lost.recovered and all(s.matched for s in res.status[lost.last + 1 :])
    with pytest.raises(Slam2dTrackingError) as err:
        check_tracking(res)
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith(f"slam2d lost track: {res.unmatched} of {len(scans)} scans unmatched")
    assert "longest unmatched stretch: scans 200–" in msg
    # tolerated (--allow-partial: the stage does not call check_tracking) the run has a pose
    # for every scan
    assert res.poses.shape == (len(scans), 3)


def test_a_track_lost_at_the_end_never_recovers() -> None:
    t, truth = loop_path(6.0, 25.0)
    scans = make_scans(room_walls(), t, truth)
    blind = [dataclasses.replace(s, ranges=np.full_like(s.ranges, np.inf)) for s in scans[140:]]
    res = run_slam2d(scans[:140] + blind, initial_pose=truth[0])
    assert res.lost_track and not res.unmatched_stretches[-1].recovered
    assert "never recovered after scan 140" in res.verdict


def test_a_search_pose_that_explains_fewer_points_does_not_beat_a_doubted_match() -> None:
    """search_doubt_inliers: both poses are judged on the doubted match's own model; a pose
    slid 8 cm off the truth explains fewer scan points than the truth does."""
    from lasermap_cli.slam2d.icp import model_scan
    from lasermap_cli.slam2d.raycast import raycast
    from lasermap_cli.slam2d.tracker import _better_on, _evaluate

    p = Slam2dParams(search_doubt_inliers=True)
    truth = np.array([3.0, 4.0, 0.3])
    grid, _ = _map_at(truth)
    r_model = raycast(grid, truth[:2], float(truth[2]), _ANGLES, range_min=0.1, range_max=20.0)
    model = model_scan(
        truth[:2], float(truth[2]), float(_ANGLES[0]), float(_ANGLES[1] - _ANGLES[0]), r_model,
        gradient=grid.gradient,
    )  # fmt: skip
    pts, _ = _scan_points(truth, seed=3)
    at_truth = _evaluate(p, model, pts, truth)
    assert _better_on(p, model, pts, truth, at_truth)
    for shift in ([0.08, 0.0, 0.0], [0.0, 0.08, 0.0], [0.0, 0.0, math.radians(3)]):
        assert not _better_on(p, model, pts, truth + np.array(shift), at_truth)


def test_keyframe_log_tracks_with_the_doubt_judged_by_inliers() -> None:
    t, truth = loop_path(40.0, 1.0, speed=0.6)
    scans = make_scans(room_walls(), t, truth)
    res = run_slam2d(scans, Slam2dParams(search_doubt_inliers=True), initial_pose=truth[0])
    ate = float(np.sqrt(np.mean(np.sum((res.poses[:, :2] - truth[:, :2]) ** 2, axis=1))))
    assert res.unmatched == 0 and res.verdict == ""
    assert ate < 0.03
