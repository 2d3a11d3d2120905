"""TSD grid, ray casting, ICP, RANSAC and the pose graph on the tiny wall scene."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from lasermap_cli.slam2d.dynamic import foreground_blobs
from lasermap_cli.slam2d.icp import (
    ModelScan,
    _count_below,
    _solve3,
    icp_point_to_line,
    model_scan,
)
from lasermap_cli.slam2d.posegraph import Edge, compose_pose, optimise_pose_graph, relative_pose
from lasermap_cli.slam2d.ransac import ransac_2d
from lasermap_cli.slam2d.raycast import raycast
from lasermap_cli.slam2d.tsd_grid import TsdGrid, integrate_scan
from tests.slam2d.walls import cast, make_scans, room_walls

BEAMS = 541
FOV = math.radians(270.0)
ANGLES = -FOV / 2 + FOV / (BEAMS - 1) * np.arange(BEAMS)


def _grid_from(pose: np.ndarray, scans: int = 5) -> TsdGrid:
    grid = TsdGrid(0.05, 0.1)
    walls = room_walls()
    for k in range(scans):
        r = cast(walls, pose[:2], pose[2] + ANGLES, 20.0) + np.random.default_rng(k).normal(
            0, 0.005, BEAMS
        )
        grid.integrate(
            pose[:2], float(pose[2]), float(ANGLES[0]), FOV / (BEAMS - 1), r, np.isfinite(r)
        )
    return grid


def test_integration_touches_only_cells_near_the_returns_and_raycast_finds_the_walls() -> None:
    pose = np.array([6.0, 1.5, 0.3])
    grid = _grid_from(pose)
    known = grid.weight > 0
    assert 0 < known.sum() < 0.2 * known.size  # a band around the walls, not the whole room
    truth = cast(room_walls(), pose[:2], pose[2] + ANGLES, 20.0)
    r = raycast(grid, pose[:2], float(pose[2]), ANGLES, range_min=0.1, range_max=20.0)
    both = np.isfinite(truth) & np.isfinite(r)
    assert both.mean() > 0.8
    assert np.median(np.abs(r[both] - truth[both])) < 0.01
    # hinted casting gives the same answer with a handful of samples per beam (beams meeting a
    # wall obliquely, where the band behind it is thinner than the one-cell bracket, get none)
    rh = raycast(grid, pose[:2], float(pose[2]), ANGLES, range_min=0.1, range_max=20.0, hints=truth)
    ok = both & np.isfinite(rh)
    assert ok.mean() > 0.8
    assert np.median(np.abs(rh[ok] - r[ok])) < 0.005


def test_integration_leaves_the_cells_outside_the_field_of_view_alone() -> None:
    """A 270° profiler sees nothing in the 90° behind it: no cell there changes (cells beyond
    the last beam once took the first beam's range)."""
    pose = np.array([6.0, 1.5, 0.3])
    grid = _grid_from(pose, scans=1)
    rows, cols = np.nonzero(grid.weight > 0)
    c = grid.cell_size
    dx = (cols + grid.gx0 + 0.5) * c - pose[0]
    dy = (rows + grid.gy0 + 0.5) * c - pose[1]
    bearing = np.angle(np.exp(1j * (np.arctan2(dy, dx) - pose[2])))
    far = np.hypot(dx, dy) > 0.5
    margin = (FOV / (BEAMS - 1)) / 2 + c / np.hypot(dx, dy)  # half a beam, one cell
    assert far.sum() > 100
    assert np.all(np.abs(bearing[far]) <= FOV / 2 + margin[far])


@pytest.mark.parametrize("incidence_deg", [0.0, 50.0])
def test_integration_stores_the_distance_across_an_oblique_wall(incidence_deg: float) -> None:
    """A wall y = 0 seen 2 m away at an incidence of 0° or 50°: 4 cm in front of it and 4 cm
    behind, the grid holds ±4 cm and a cell near the wall weighs cos² of the incidence; with
    ``perpendicular=False`` it holds the distance along the ray (4 cm / cos 50° = 6.2 cm)."""
    incidence = math.radians(incidence_deg)
    origin = np.array([0.0, 2.0 * math.cos(incidence)])
    walls = np.array([[-20.0, 0.0, 20.0, 0.0]])
    # the sensor looks along the ray that meets the wall at the given incidence
    yaw = -math.pi / 2 + incidence
    angles = np.radians(np.linspace(-10.0, 10.0, 201))
    r = cast(walls, origin, yaw + angles, 20.0)
    grid = TsdGrid(0.01, 0.1)
    grid.integrate(origin, yaw, float(angles[0]), float(angles[1] - angles[0]), r, np.isfinite(r))
    hit = origin + 2.0 * np.array([math.cos(yaw), math.sin(yaw)])  # where the middle ray lands
    probe = np.array([[hit[0], 0.04], [hit[0], -0.04]])
    sdf, known = grid.sample(probe)
    assert known.all()
    assert np.allclose(sdf, [0.04, -0.04], atol=0.003), sdf
    # the weight of the cell holding the front probe: cos² of its own ray's incidence
    centre = (np.floor(probe[0] / grid.cell_size) + 0.5) * grid.cell_size
    ray = (centre - origin) / np.hypot(*(centre - origin))
    assert grid.weight_at(probe[:1])[0] == pytest.approx(ray[1] ** 2, rel=0.01)
    # the projective distance along the ray, as KinectFusion stores it: 1/cos as much, weight 1
    along = TsdGrid(0.01, 0.1)
    integrate_scan(
        [along],
        origin,
        yaw,
        float(angles[0]),
        float(angles[1] - angles[0]),
        r,
        np.isfinite(r),
        perpendicular=False,
    )
    sdf, _ = along.sample(probe[:1])
    assert sdf[0] == pytest.approx(0.04 / math.cos(incidence), abs=0.004)
    assert along.weight_at(probe[:1])[0] == 1.0


def test_grid_grows_in_tiles_and_keeps_its_content() -> None:
    grid = _grid_from(np.array([6.0, 1.5, 0.3]), scans=1)
    before = float(np.nansum(grid.sdf)), float(grid.weight.sum())
    grid.ensure(-30.0, -20.0, 40.0, 30.0)
    assert grid.origin[0] <= -30.0 and grid.origin[1] <= -20.0
    assert float(np.nansum(grid.sdf)) == pytest.approx(before[0])
    assert float(grid.weight.sum()) == pytest.approx(before[1])
    assert grid.shape[0] % grid.tile == 0 and grid.shape[1] % grid.tile == 0
    # unknown cells (weight 0) hold NaN, known ones a finite distance
    np.testing.assert_array_equal(np.isnan(grid.sdf), grid.weight == 0)


def _model_and_scene(true_pose: np.ndarray, model_pose: np.ndarray):  # type: ignore[no-untyped-def]
    grid = _grid_from(model_pose)
    r_model = raycast(
        grid, model_pose[:2], float(model_pose[2]), ANGLES, range_min=0.1, range_max=20.0
    )
    model = model_scan(
        model_pose[:2], float(model_pose[2]), float(ANGLES[0]), FOV / (BEAMS - 1), r_model,
        gradient=grid.gradient,
    )  # fmt: skip
    scan = make_scans(room_walls(), np.array([0.0]), true_pose[None, :])[0]
    return model, scan.points()


def test_point_to_line_icp_recovers_a_small_offset() -> None:
    truth = np.array([6.3, 1.6, 0.33])
    model, pts = _model_and_scene(truth, np.array([6.0, 1.5, 0.3]))
    res = icp_point_to_line(model, pts, truth + np.array([0.06, -0.05, math.radians(2.0)]))
    assert np.hypot(*(res.pose[:2] - truth[:2])) < 0.005
    assert abs(res.pose[2] - truth[2]) < math.radians(0.1)
    assert res.inlier_ratio > 0.95 and res.rms < 0.02


def test_the_weak_axis_vote_recovers_a_corridor_end_the_gate_dropped() -> None:
    """A corridor whose axis only four returns see (a 35 cm post 9 m ahead) and a prediction
    12 cm ahead: the Huber weights and the prior hold ICP near the prediction until its gate
    drops the post; the returns that see the axis vote it back (the 1 cm prior against four
    returns still holds the solution a few centimetres towards the prediction)."""
    corridor = np.array(
        [
            [-50.0, 0.0, 60.0, 0.0],
            [-50.0, 2.4, 60.0, 2.4],
            [15.0, 1.0, 15.0, 1.35],
            [15.0, 1.35, 15.3, 1.35],
            [15.3, 1.35, 15.3, 1.0],
            [15.3, 1.0, 15.0, 1.0],
        ]
    )
    truth = np.array([6.0, 1.2, 0.0])
    grid = TsdGrid(0.05, 0.1)
    for k in range(5):
        r = cast(corridor, truth[:2], truth[2] + ANGLES, 20.0)
        r += np.random.default_rng(k).normal(0, 0.003, BEAMS)
        grid.integrate(truth[:2], 0.0, float(ANGLES[0]), FOV / (BEAMS - 1), r, np.isfinite(r))
    r_model = raycast(grid, truth[:2], 0.0, ANGLES, range_min=0.1, range_max=20.0)
    model = model_scan(
        truth[:2], 0.0, float(ANGLES[0]), FOV / (BEAMS - 1), r_model, gradient=grid.gradient
    )
    r = cast(corridor, truth[:2], ANGLES, 20.0)
    ok = np.isfinite(r)
    scene = np.column_stack([r[ok] * np.cos(ANGLES[ok]), r[ok] * np.sin(ANGLES[ok])])
    ahead = truth + np.array([0.12, 0.0, 0.0])
    held = icp_point_to_line(model, scene, ahead)
    voted = icp_point_to_line(model, scene, ahead, weak_axis_search=0.3)
    assert abs(held.pose[0] - truth[0]) > 0.1
    assert abs(voted.pose[0] - truth[0]) < 0.05
    assert abs(voted.pose[1] - truth[1]) < 0.01
    # nearer the truth the data hold by themselves, and the vote changes nothing
    near = icp_point_to_line(model, scene, truth + np.array([0.04, 0.0, 0.0]))
    assert np.array_equal(
        near.pose,
        icp_point_to_line(
            model, scene, truth + np.array([0.04, 0.0, 0.0]), weak_axis_search=0.3
        ).pose,
    )


def test_ransac_brings_a_large_offset_into_the_icp_basin() -> None:
    truth = np.array([6.3, 1.6, 0.33])
    model, pts = _model_and_scene(truth, np.array([6.0, 1.5, 0.3]))
    guess = truth + np.array([0.3, -0.25, math.radians(12.0)])
    bad = icp_point_to_line(model, pts, guess, max_distance=0.1)
    assert np.hypot(*(bad.pose[:2] - truth[:2])) > 0.05  # ICP alone stays out
    sub = pts[::4]
    c, s = math.cos(guess[2]), math.sin(guess[2])
    scene_map = sub @ np.array([[c, s], [-s, c]]) + guess[:2]
    model_pts = model.points[model.valid][::4]
    rr = ransac_2d(
        model_pts, scene_map, guess[:2], model.distances, np.random.default_rng(0),
        iterations=50, max_translation=0.5, max_rotation=math.radians(20.0),
    )  # fmt: skip
    start = np.array(
        [guess[0] + rr.translation[0], guess[1] + rr.translation[1], guess[2] + rr.angle]
    )
    assert np.hypot(*(start[:2] - truth[:2])) < 0.1
    res = icp_point_to_line(model, pts, start)
    assert np.hypot(*(res.pose[:2] - truth[:2])) < 0.01


def _check_association(model: ModelScan, queries: np.ndarray, window: int) -> None:
    beam, dist = model.associate(queries, window)
    n = len(model.valid)
    d = queries - model.origin
    phi = np.mod(np.arctan2(d[:, 1], d[:, 0]) - (model.yaw + model.angle_min), 2 * math.pi)
    centre = np.rint(phi / model.angle_increment).astype(int)
    for q, c, b, r in zip(queries, centre, beam, dist, strict=True):
        near = [k for k in range(c - window, c + window + 1) if 0 <= k < n and model.valid[k]]
        if not near:
            assert b == -1 and r == math.inf
            continue
        ref = [float(np.hypot(*(q - model.points[k]))) for k in near]
        assert b == near[int(np.argmin(ref))] and r == pytest.approx(min(ref), abs=1e-12)


def test_association_is_the_nearest_of_the_neighbouring_model_beams() -> None:
    """Against a direct reference: the projective beam ±window, beams without a model point
    skipped, −1 and inf outside the field of view or where no neighbour has a point."""
    truth = np.array([6.3, 1.6, 0.33])
    model, pts = _model_and_scene(truth, np.array([6.0, 1.5, 0.3]))
    c, s = math.cos(truth[2]), math.sin(truth[2])
    in_map = pts @ np.array([[c, s], [-s, c]]) + truth[:2]
    rng = np.random.default_rng(1)
    queries = np.concatenate([in_map, rng.uniform([-5, -5], [20, 15], (2000, 2))])
    for window in (0, 1, 2):
        _check_association(model, queries, window)
    # a negative increment (beams counted clockwise) keeps the same rule: the projective beam
    # index is then negative for almost every point, and those points find no model point
    _check_association(
        dataclasses.replace(model, angle_increment=-model.angle_increment), queries, 1
    )
    with pytest.raises(ValueError, match="window"):
        model.associate(queries, 3)


def _points_around(grid: TsdGrid, margin: float, n: int, *, seed: int) -> np.ndarray:
    """``n`` uniform random points over the grid's extent and ``margin`` m beyond it."""
    x0, y0 = grid.origin
    rows, cols = grid.shape
    c = grid.cell_size
    lo, hi = [x0 - margin, y0 - margin], [x0 + cols * c + margin, y0 + rows * c + margin]
    return np.random.default_rng(seed).uniform(lo, hi, (n, 2))


def test_the_known_prefilter_never_drops_a_valid_sample() -> None:
    grid = _grid_from(np.array([6.0, 1.5, 0.3]))
    xy = _points_around(grid, 1.0, 200_000, seed=2)
    _, valid = grid.sample(xy)
    maybe = grid.weight_at(xy) > 0
    assert valid.sum() > 1000
    assert np.all(maybe[valid])
    assert maybe.mean() < 0.3  # it does rule out most of the unknown space


def test_sampling_agrees_with_a_direct_bilinear_reference() -> None:
    """The compiled lookups against the textbook formulas: bilinear over the 4 cells whose
    centres surround the point (valid only when all 4 are in the grid and known), the weight of
    the cell containing it, and central differences one cell apart; NaN and far-off points are
    not valid."""
    grid = _grid_from(np.array([6.0, 1.5, 0.3]))
    x0, y0 = grid.origin
    rows, cols = grid.shape
    c = grid.cell_size
    xy = _points_around(grid, 0.2, 50_000, seed=4)
    near = np.flatnonzero(grid.weight_at(xy) > 0)  # most of the grid is unknown
    xy = np.concatenate([xy[:5000], xy[near], [[np.nan, 1.0], [1.0, np.inf], [1e30, -1e30]]])

    u = (xy[:, 0] - x0) / c - 0.5
    v = (xy[:, 1] - y0) / c - 0.5
    i, j = np.floor(u), np.floor(v)
    inside = (i >= 0) & (j >= 0) & (i < cols - 1) & (j < rows - 1)
    ii, jj = np.where(inside, i, 0).astype(int), np.where(inside, j, 0).astype(int)
    with np.errstate(invalid="ignore"):  # inf − inf at the infinite point
        fu, fv = u - i, v - j
    s = grid.sdf.astype(np.float64)
    ref = (s[jj, ii] * (1 - fu) + s[jj, ii + 1] * fu) * (1 - fv) + (
        s[jj + 1, ii] * (1 - fu) + s[jj + 1, ii + 1] * fu
    ) * fv
    ref_ok = inside & np.isfinite(ref)
    value, ok = grid.sample(xy)
    assert ref_ok.sum() > 1000
    np.testing.assert_array_equal(ok, ref_ok)
    np.testing.assert_allclose(value[ok], ref[ok], atol=1e-12)
    assert np.all(value[~ok] == 0.0)

    ci = np.floor(np.nan_to_num((xy[:, 0] - x0) / c, nan=-1, posinf=-1, neginf=-1))
    cj = np.floor(np.nan_to_num((xy[:, 1] - y0) / c, nan=-1, posinf=-1, neginf=-1))
    held = (ci >= 0) & (cj >= 0) & (ci < cols) & (cj < rows)
    w_ref = np.where(
        held, grid.weight[np.where(held, cj, 0).astype(int), np.where(held, ci, 0).astype(int)], 0
    )
    np.testing.assert_array_equal(grid.weight_at(xy), w_ref)

    grad, g_ok = grid.gradient(xy)
    h = np.array([[c, 0.0], [-c, 0.0], [0.0, c], [0.0, -c]])
    parts = [grid.sample(xy + d) for d in h]
    np.testing.assert_array_equal(g_ok, np.all([k for _, k in parts], axis=0))
    np.testing.assert_allclose(grad[g_ok, 0], ((parts[0][0] - parts[1][0]) / (2 * c))[g_ok])
    np.testing.assert_allclose(grad[g_ok, 1], ((parts[2][0] - parts[3][0]) / (2 * c))[g_ok])


def test_the_small_icp_solves_agree_with_lapack() -> None:
    """The adjugate solve and the inertia count that replace `solve` / `eigvalsh` per ICP step."""
    rng = np.random.default_rng(3)
    for _ in range(500):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        lam = rng.choice([0.05, 0.5, 0.99, 1.01, 3.0, 200.0, 1e4, 5e5], 3)
        H = q @ np.diag(lam) @ q.T
        H = 0.5 * (H + H.T)
        g = rng.normal(size=3)
        x = _solve3(H, g)
        # backward stable, as LAPACK is: the residual is at the rounding level of H x
        assert np.linalg.norm(H @ x - g) <= 1e-14 * np.linalg.norm(H, 2) * np.linalg.norm(x)
        assert _count_below(H, 1.0) == int((np.linalg.eigvalsh(H) <= 1.0).sum())
    # a matrix that is not positive definite in floating point falls back to LAPACK
    indefinite = np.diag([1.0, -1.0, 2.0])
    np.testing.assert_allclose(_solve3(indefinite, np.ones(3)), [1.0, -1.0, 0.5])
    singular = np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    with pytest.raises(np.linalg.LinAlgError):
        _solve3(singular, np.ones(3))


def test_pose_graph_closes_a_square() -> None:
    rng = np.random.default_rng(3)
    truth = np.array(
        [[0, 0, 0], [4, 0, math.pi / 2], [4, 4, math.pi], [0, 4, -math.pi / 2], [0, 0, 0]], float
    )
    odo = [truth[0]]
    edges = []
    for i in range(4):
        rel = (
            relative_pose(truth[i], truth[i + 1])
            + np.array([0.05, 0.0, 0.02])
            + rng.normal(0, 0.005, 3)
        )
        edges.append(Edge(i, i + 1, rel, np.diag([100.0, 100.0, 1000.0])))
        odo.append(compose_pose(odo[-1], rel))
    drift = np.hypot(*(odo[-1][:2] - truth[-1][:2]))
    edges.append(Edge(0, 4, np.zeros(3), np.diag([1e4, 1e4, 1e5]), robust=True))
    opt = optimise_pose_graph(np.array(odo), edges)
    assert drift > 0.2
    assert np.hypot(*(opt[-1][:2] - truth[-1][:2])) < 0.02
    assert np.allclose(opt[0], truth[0])


def test_foreground_blobs_are_small_runs_in_front_of_the_background() -> None:
    inc = math.radians(0.5)
    n = 361
    angles = inc * np.arange(n) - math.radians(90)
    ranges = 5.0 / np.maximum(np.cos(angles), 0.2)  # a wall ahead
    valid = np.ones(n, bool)
    person = slice(170, 182)  # 12 beams at 2 m: ~0.2 m wide
    ranges[person] = 2.0
    ranges[100] = 1.0  # a single stray return: an edge, not a person
    wide = slice(250, 330)  # 80 beams at 2 m: ~1.4 m wide, a cupboard
    ranges[wide] = 2.0
    ranges[:4] = 1.5  # at the edge of the field of view: what lies beyond is unknown
    ranges[40:46] = 3.0  # a run with no return on either side is a blob too
    valid[39] = valid[46] = False
    label = foreground_blobs(ranges, valid, inc)
    blobs = {int(k): np.flatnonzero(label == k) for k in np.unique(label[label >= 0])}
    assert sorted(tuple(b) for b in blobs.values()) == [
        tuple(range(40, 46)),
        tuple(range(170, 182)),
    ]
    assert np.all(foreground_blobs(ranges, valid, inc, min_jump=4.0)[person] < 0)
