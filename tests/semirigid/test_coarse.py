"""The coarse step (`lasermap_cli.semirigid.coarse`) on small synthetic scenes: candidate links,
the pose graph, the degeneracy of point-to-plane pairs, pair registration and the whole step."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.semirigid.coarse import (
    Edge,
    SectionLinks,
    _between,
    _compose,
    _constrained,
    _odometry_information,
    _register_pair,
    _Section,
    _sigma,
    _worth_registering,
    candidate_links,
    coarse_register,
    solve_pose_graph,
)
from lasermap_cli.semirigid.params import RefineParams

F64 = NDArray[np.float64]


def _room(rng: np.random.Generator, n: int, size: tuple[float, float] = (12.0, 8.0)) -> F64:
    """``n`` points on the four walls (height 0–3 m) of a box room and a few pillars."""
    w, h = size
    side = rng.integers(0, 6, n)
    t = rng.uniform(0, 1, n)
    z = rng.uniform(0.0, 3.0, n)
    x = np.select(
        [side == 0, side == 1, side == 2, side == 3, side == 4],
        [t * w, t * w, np.zeros(n), np.full(n, w), 0.3 * w + 0.5 * t],
        0.7 * w + 0.5 * np.zeros(n),
    )
    y = np.select(
        [side == 0, side == 1, side == 2, side == 3, side == 4],
        [np.zeros(n), np.full(n, h), t * h, t * h, np.full(n, 0.5 * h)],
        0.3 * h + 0.5 * t,
    )
    return np.column_stack([x, y, z]) + rng.normal(scale=0.003, size=(n, 3))


def test_candidate_links_take_neighbours_and_revisits() -> None:
    # a walk out along x and back: section 0 and 5 are at the same place, 10 m walked apart
    centres = np.array([[0, 0], [2, 0], [4, 0], [6, 0], [3, 0.5], [0.2, 0.5]], float)
    walked = np.array([0.0, 2, 4, 6, 9, 12])
    links = candidate_links(centres, walked, radius=1.0, growth=0.05, neighbours=1)
    pairs = set(zip(links.lo.tolist(), links.hi.tolist(), strict=True))
    assert {(0, 1), (1, 2), (2, 3), (3, 4), (4, 5)} <= pairs
    assert (0, 5) in pairs  # 0.54 m apart after 12 m walked: within 1 + 0.05 · 12
    loop = {(a, b) for a, b, lp in zip(links.lo, links.hi, links.loop, strict=True) if lp}
    assert (0, 5) in loop and (0, 1) not in loop


def test_pose_graph_closes_a_loop_and_downweights_a_wrong_link() -> None:
    rng = np.random.default_rng(4)
    n = 12
    angle = np.linspace(0, 2 * np.pi, n, endpoint=False)
    truth = np.column_stack([5 * np.cos(angle), 5 * np.sin(angle), angle + np.pi / 2])
    # the input: odometry with a drift in heading (0.5° per step)
    steps = [_between(truth[i], truth[i + 1]) for i in range(n - 1)]
    start = [truth[0]]
    for s in steps:
        start.append(_compose(start[-1], s + np.array([0.0, 0.0, np.radians(0.5)])))
    start_a = np.array(start)
    info_odo = _odometry_information(2.6, RefineParams())
    edges = [
        Edge(i, i + 1, _between(start_a[i], start_a[i + 1]), info_odo, odometry=True)
        for i in range(n - 1)
    ]
    strong = np.diag([1e4, 1e4, 1e6])
    for i in range(n - 1):
        z = _between(truth[i], truth[i + 1]) + rng.normal(scale=[0.002, 0.002, 1e-4])
        edges.append(Edge(i, i + 1, z, strong))
    edges.append(Edge(0, n - 1, _between(truth[0], truth[n - 1]), strong, loop=True))
    # a registration caught in a wrong minimum: 1 m off
    edges.append(
        Edge(2, 9, _between(truth[2], truth[9]) + np.array([1.0, 0.0, 0.0]), strong, loop=True)
    )
    solved, weights = solve_pose_graph(start_a, edges)
    err = np.abs(_between(truth, solved))
    assert err[:, :2].max() < 0.02 and np.degrees(err[:, 2].max()) < 0.1
    assert weights[-1] < 0.05 < 0.5 < weights[-2]


def test_pairs_on_a_corridor_leave_its_axis_free() -> None:
    rng = np.random.default_rng(1)
    # a corridor along x: every normal faces ±y
    p = np.column_stack([rng.uniform(-10, 10, 500), rng.choice([-1.0, 1.0], 500), np.zeros(500)])
    n = np.column_stack([np.zeros(500), -p[:, 1], np.zeros(500)])
    J = np.column_stack([n[:, 0], n[:, 1], n[:, 1] * p[:, 0] - n[:, 0] * p[:, 1]])
    info, grad = _constrained(J.T @ J, J.T @ rng.normal(size=500), 500.0, 5.0)
    assert abs(info[0, 0]) < 1e-9 and abs(grad[0]) < 1e-9
    assert info[1, 1] > 100 and info[2, 2] > 100


def test_register_pair_recovers_a_shift_in_a_room_and_holds_a_corridor() -> None:
    rng = np.random.default_rng(2)
    params = RefineParams()
    room = _room(rng, 30_000)
    target = _Section(room, params)
    truth = np.array([0.3, -0.2, np.radians(1.5)])  # source frame → target frame
    c, s = np.cos(truth[2]), np.sin(truth[2])
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    source_pts = (_room(rng, 30_000) - [truth[0], truth[1], 0.0]) @ R
    source = _Section(source_pts, params)
    prior = _odometry_information(100.0, params)  # a loop: a wide prior (σ 0.5 m, 5°)
    pose, info, share, pairs = _register_pair(target, source, np.zeros(3), prior, params)
    err = _between(truth, pose)
    assert np.abs(err[:2]).max() < 0.01 and abs(np.degrees(err[2])) < 0.05
    assert share > 0.5 and pairs > 1000 and np.linalg.eigvalsh(info).min() > 0
    # a bare corridor along x (the two long walls only): x stays where the prior put it
    wall = rng.uniform(0, 1, 20_000) < 0.5
    corridor = np.column_stack(
        [rng.uniform(-8, 8, 20_000), np.where(wall, -1.0, 1.0), rng.uniform(0, 3, 20_000)]
    )
    a = _Section(corridor, params)
    b = _Section(corridor + np.array([0.0, 0.05, 0.0]), params)
    pose, info, _, _ = _register_pair(a, b, np.array([0.2, 0.0, 0.0]), prior, params)
    assert abs(pose[0] - 0.2) < 1e-6 and abs(pose[1] + 0.05) < 0.005
    assert abs(info[0, 0]) < 1e-6


def test_coarse_register_removes_a_drift_round_a_room() -> None:
    """A walk round a 12 × 8 m room with pillars, every slice seeing 300 wall points; the input
    drifts by 0.3 m and 1.5° by the end: the coarse step brings the end back."""
    base, node, times, truth, heading = _room_walk()
    u = times / times[-1]
    drifted = truth.copy()
    yaw = np.radians(1.5) * u**2
    drifted[:, 0, 3] += 0.3 * u**2
    cy, sy = np.cos(heading + yaw), np.sin(heading + yaw)
    drifted[:, 0, 0], drifted[:, 0, 1], drifted[:, 1, 0], drifted[:, 1, 1] = cy, -sy, sy, cy
    result = coarse_register(base, node, times, drifted, RefineParams(coarse=True))
    before = np.linalg.norm(drifted[:, :2, 3] - truth[:, :2, 3], axis=1).max()
    after = np.linalg.norm(result.poses[:, :2, 3] - truth[:, :2, 3], axis=1).max()
    assert before > 0.25 and after < 0.05
    assert np.allclose(result.poses[:, 2, 3], drifted[:, 2, 3])  # the height stays
    assert result.loop.any() and len(result.as_dict()["sections"]) == len(result.moved_m)


def test_section_sigma_is_infinite_where_the_links_leave_a_direction_free() -> None:
    # one link whose pairs pinned across and the heading only (a corridor along x)
    edge = Edge(0, 1, np.array([1.0, 0.0, 0.0]), np.diag([0.0, 1e4, 1e6]))
    sigma = _sigma(3, [edge])
    assert np.isinf(sigma[:2, 0]).all() and np.isfinite(sigma[:2, 1:]).all()
    assert np.isinf(sigma[2]).all()  # unlinked
    np.testing.assert_allclose(sigma[1, 1], 0.01)


def _room_walk(n: int = 400) -> tuple[F64, NDArray[np.int64], F64, F64, F64]:
    """A walk round the room of `_room`, every slice seeing 300 wall points: the points in
    base_link, their slice, the slice times, the true poses and the true headings."""
    rng = np.random.default_rng(3)
    times = np.linspace(0, 40, n)
    angle = 2 * np.pi * times / times[-1]
    heading = angle + np.pi / 2
    truth = np.repeat(np.eye(4)[None], n, axis=0)
    truth[:, 0, 3], truth[:, 1, 3], truth[:, 2, 3] = (
        6 + 3.5 * np.cos(angle),
        4 + 2.5 * np.sin(angle),
        1.3,
    )
    c, s = np.cos(heading), np.sin(heading)
    truth[:, 0, 0], truth[:, 0, 1], truth[:, 1, 0], truth[:, 1, 1] = c, -s, s, c
    node = np.repeat(np.arange(n), 300)
    local = _room(rng, n * 300) - truth[node, :3, 3]
    base = np.einsum("pji,pj->pi", truth[node, :3, :3], local)
    return base, node, times, truth, heading


def test_rounds_rebuild_the_sections_a_fast_error_bends() -> None:
    """A heading error that grows 6° over the walk without bending the path (the rig seems to
    crab) bends every 3 s section by a few centimetres: one round leaves centimetres, a second
    round, rebuilding the sections from the first one's poses, removes most of the rest."""
    base, node, times, truth, heading = _room_walk()
    drifted = truth.copy()
    turned = heading + np.radians(6.0) * times / times[-1]
    c, s = np.cos(turned), np.sin(turned)
    drifted[:, 0, 0], drifted[:, 0, 1], drifted[:, 1, 0], drifted[:, 1, 1] = c, -s, s, c

    def error(rounds: int) -> float:
        params = RefineParams(coarse=True, coarse_rounds=rounds)
        poses = coarse_register(base, node, times, drifted, params).poses
        return float(np.linalg.norm(poses[:, :2, 3] - truth[:, :2, 3], axis=1).max())

    one, two = error(1), error(2)
    assert two < 0.5 * one and two < 0.015


def test_overlap_test_registers_only_sections_that_can_pair() -> None:
    rng = np.random.default_rng(5)
    params = RefineParams(coarse=True)
    room = _Section(_room(rng, 20_000), params)
    frames = np.array([[0.0, 0.0, 0.0], [0.3, 0.2, 0.05], [40.0, 0.0, 0.0]])
    cand = SectionLinks(np.array([0, 0]), np.array([1, 2]), np.array([False, True]))
    keep = _worth_registering([room, room, room], frames, cand, params)
    assert keep.tolist() == [True, False]  # the same room 40 m away cannot pair
