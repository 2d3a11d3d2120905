"""The building blocks: LUM links, point-to-plane terms, pairing, weights, subsampling, config."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from lasermap_cli.config.base import params_from
from lasermap_cli.config.refine import RefineConfig
from lasermap_cli.errors import StageError
from lasermap_cli.semirigid import RefineParams, refine_trajectory
from lasermap_cli.semirigid.consistent import lum_links
from lasermap_cli.semirigid.linear import Blend, NormalEquations, point_jacobians
from lasermap_cli.semirigid.pairs import closest_pairs, estimate_normals, neighbourhoods
from lasermap_cli.semirigid.poses import (
    apply_twists,
    blend_points,
    correction_steps,
    interpolate_points,
    node_interval,
)
from lasermap_cli.semirigid.robust import robust_scale, robust_weights
from lasermap_cli.semirigid.sections import (
    nearest_section,
    section_representatives,
    spread_section_twists,
    voxel_subsample,
)

XI = np.array([0.05, -0.02, 0.03, 0.01, -0.02, 0.015])


def _displaced(n: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    p = rng.uniform(-5, 5, (n, 3))
    R, t = apply_twists(np.eye(3)[None], np.zeros((1, 3)), XI[None])
    return p, p @ R[0].T + t[0]


def _fix_first(eq: NormalEquations) -> None:
    info = np.eye(6)[None] * 1e12
    eq.add_unary(np.zeros(1, np.int64), info, np.zeros((1, 6)))


def test_lum_link_recovers_the_relative_pose() -> None:
    p, q = _displaced()
    n = len(p)
    links, sigma = lum_links(
        np.zeros(n, np.int64), np.ones(n, np.int64), p, q, np.ones(n), min_pairs=10
    )
    assert links.count.tolist() == [n]
    eq = NormalEquations(2)
    eq.add_links(links.lo, links.hi, links.info, links.grad)
    _fix_first(eq)
    xi = eq.solve()
    # one linearised step: first-order accurate
    np.testing.assert_allclose(xi[1], -XI, atol=2e-3)
    assert sigma[0] < 0.05


def test_lum_drops_links_with_too_few_pairs() -> None:
    p, q = _displaced(100)
    links, _ = lum_links(
        np.zeros(100, np.int64), np.ones(100, np.int64), p, q, np.ones(100), min_pairs=250
    )
    assert len(links.lo) == 0


@pytest.mark.parametrize("swap", [False, True])
def test_point_to_plane_link_either_order(swap: bool) -> None:
    p, q = _displaced()
    rng = np.random.default_rng(1)
    normals = rng.normal(size=p.shape)
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    J = point_jacobians(normals, 0.5 * (p + q))
    r0 = np.einsum("ij,ij->i", normals, p - q)
    a, b = Blend(np.zeros(len(p), np.int64)), Blend(np.ones(len(p), np.int64))
    eq = NormalEquations(2)
    if swap:
        eq.add_blended_terms(b, a, J, -r0, np.ones(len(p)))
    else:
        eq.add_blended_terms(a, b, J, r0, np.ones(len(p)))
    _fix_first(eq)
    np.testing.assert_allclose(eq.solve()[1], -XI, atol=2e-3)


@pytest.mark.parametrize("blend_b", [True, False])
def test_blended_terms_match_the_dense_normal_equations(blend_b: bool) -> None:
    """``add_blended_terms`` against ``Σ w (dr/dξ)ᵀ(dr/dξ)`` assembled densely, each side
    blending two nodes (or the second side one node, as the floor plane)."""
    rng = np.random.default_rng(5)
    n, P = 9, 60
    lo_a, lo_b = rng.integers(0, n - 1, P), rng.integers(0, n - 1, P)
    lo_b[:4] = lo_a[:4] + 1  # a side's second node is the other side's first
    alpha, beta = rng.uniform(0, 1, P), rng.uniform(0, 1, P)
    J = rng.normal(size=(P, 6))
    r0, w = rng.normal(size=P), rng.uniform(0.5, 2.0, P)
    eq = NormalEquations(n)
    eq.add_blended_terms(Blend(lo_a, alpha), Blend(lo_b, beta if blend_b else None), J, r0, w)
    H = np.zeros((6 * n, 6 * n))
    b = np.zeros(6 * n)
    for k in range(P):
        row = np.zeros(6 * n)  # d residual / d ξ
        slots = [(lo_a[k], 1 - alpha[k]), (lo_a[k] + 1, alpha[k])]
        slots += [(lo_b[k], beta[k] - 1), (lo_b[k] + 1, -beta[k])] if blend_b else [(lo_b[k], -1)]
        for node, c in slots:
            row[6 * node : 6 * node + 6] += c * J[k]
        H += w[k] * np.outer(row, row)
        b -= w[k] * r0[k] * row
    np.testing.assert_allclose(eq.matrix().toarray(), H, atol=1e-10)
    np.testing.assert_allclose(eq.rhs.reshape(-1), b, atol=1e-10)


def test_unblended_terms_are_links() -> None:
    p, q = _displaced()
    normals = np.tile([0.0, 0.6, 0.8], (len(p), 1))
    J = point_jacobians(normals, 0.5 * (p + q))
    r0 = np.einsum("ij,ij->i", normals, p - q)
    a, b = np.zeros(len(p), np.int64), np.ones(len(p), np.int64)
    eq_links, eq_points = NormalEquations(2), NormalEquations(2)
    eq_links.add_links(
        np.zeros(1, np.int64), np.ones(1, np.int64), (J.T @ J)[None], (J.T @ r0)[None]
    )
    eq_points.add_blended_terms(Blend(a), Blend(b), J, r0, np.ones(len(p)))
    np.testing.assert_allclose(eq_points.matrix().toarray(), eq_links.matrix().toarray())
    np.testing.assert_allclose(eq_points.rhs, eq_links.rhs)


def test_node_interval_brackets_each_time() -> None:
    nodes = np.array([0.0, 1.0, 3.0])
    i, alpha = node_interval(nodes, np.array([-1.0, 0.0, 0.5, 1.0, 2.5, 3.0, 4.0]))
    assert i.tolist() == [0, 0, 0, 1, 1, 1, 1]
    np.testing.assert_allclose(alpha, [0.0, 0.0, 0.5, 0.0, 0.75, 1.0, 1.0])


def test_pairs_only_between_points_far_apart_in_time() -> None:
    rng = np.random.default_rng(2)
    xyz = rng.uniform(0, 1, (3000, 3))
    times = np.repeat(np.arange(30.0), 100)  # 30 "sweeps" at the same place
    ia, ib, d = closest_pairs(xyz, times, max_distance=0.3, min_separation=6.0)
    assert len(ia) > 2500
    assert np.all(np.abs(times[ia] - times[ib]) >= 6.0)
    assert np.all(d <= 0.3)


def test_pairs_are_the_nearest_partner_far_enough_in_time() -> None:
    """Against brute force, with each point's own sweep crowding its neighbour list."""
    rng = np.random.default_rng(4)
    xyz = rng.uniform(0, 1, (1200, 3))
    xyz[:1000] *= 0.05  # a dense sweep …
    times = np.where(np.arange(1200) < 1000, 0.0, 10.0)  # … and a sparse pass 10 s later
    ia, ib, d = closest_pairs(xyz, times, max_distance=2.0, min_separation=5.0)
    dist = np.linalg.norm(xyz[:, None] - xyz[None], axis=2)
    dist[np.abs(times[:, None] - times[None]) < 5.0] = np.inf
    assert len(ia) == 1200
    np.testing.assert_array_equal(ib, np.argmin(dist, axis=1)[ia])
    np.testing.assert_allclose(d, dist.min(axis=1)[ia])


def test_normals_of_a_plane() -> None:
    """A tilted plane sampled on a jittered grid (as the voxel sample leaves it)."""
    rng = np.random.default_rng(3)
    gx, gy = np.meshgrid(np.arange(25) * 0.1, np.arange(20) * 0.1)
    xy = np.column_stack([gx.ravel(), gy.ravel()]) + rng.uniform(-0.01, 0.01, (500, 2))
    xyz = np.column_stack([xy, 0.1 * xy[:, 0]])
    around = neighbourhoods(xyz, np.zeros(500, np.int64), neighbours=9)  # 3 × 3 cells
    assert around.shape == (500, 9) and np.all(around[:, 0] == np.arange(500))
    normals, flat = estimate_normals(xyz, around)
    expect = np.array([-0.1, 0.0, 1.0]) / np.sqrt(1.01)
    assert np.all(np.abs(normals @ expect) > 0.999)
    assert np.median(flat) > 0.85


def test_a_line_of_points_is_not_flat() -> None:
    """One scan line on a wall has no normal: any direction about the line fits it."""
    t = np.linspace(0, 1, 200)
    xyz = np.column_stack([t, 0.3 * t, np.full(200, 2.0)])
    _, flat = estimate_normals(xyz, neighbourhoods(xyz, np.zeros(200, np.int64)))
    assert np.all(flat < 0.01)


def test_robust_weights() -> None:
    r = np.array([0.0, 0.01, 0.1])
    assert robust_scale(np.array([0.01, -0.01, 0.01])) == pytest.approx(0.014826)
    np.testing.assert_allclose(robust_weights(r, 0.01, "huber", 2.0), [1.0, 1.0, 0.2])
    np.testing.assert_allclose(robust_weights(r, 0.01, "cauchy", 1.0), [1.0, 0.5, 1 / 101])
    np.testing.assert_allclose(robust_weights(r, 0.01, "none", 1.0), 1.0)


def test_voxel_subsample_keeps_one_point_per_cell_and_group() -> None:
    xyz = np.array([[0.01, 0.01, 0.01], [0.05, 0.05, 0.05], [0.5, 0.0, 0.0], [0.05, 0.05, 0.05]])
    keep = voxel_subsample(xyz, np.array([0, 0, 0, 1]), 0.1)
    assert keep.tolist() == [1, 2, 3]  # the one nearest the cell centre, per group


def test_sections_spread_linearly() -> None:
    reps = section_representatives(250, 100)
    assert reps.tolist() == [0, 100, 200, 249]
    assert nearest_section(np.array([0, 49, 51, 240]), reps).tolist() == [0, 0, 1, 3]
    xi = spread_section_twists(np.array([[0.0] * 6, [1.0] * 6, [0.0] * 6, [0.0] * 6]), reps, 250)
    assert xi[50, 0] == pytest.approx(0.5)
    assert xi[100, 5] == pytest.approx(1.0)


def test_interpolation_and_steps() -> None:
    times = np.array([0.0, 1.0])
    R = np.repeat(np.eye(3)[None], 2, axis=0)
    R[1] = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90° yaw
    t = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    out = interpolate_points(times, R, t, np.array([0.5]), np.array([[1.0, 0.0, 0.0]]))
    h = np.sqrt(0.5)
    np.testing.assert_allclose(out[0], [1.0 + h, h, 0.0], atol=1e-12)
    d = correction_steps(np.repeat(np.eye(3)[None], 3, axis=0), np.zeros((3, 3)))
    assert d.shape == (2, 6) and np.all(d == 0)


def test_interpolation_is_slerp_between_the_poses_around_each_time() -> None:
    from scipy.spatial.transform import Rotation, Slerp

    rng = np.random.default_rng(4)
    times = np.cumsum(rng.uniform(0.01, 0.05, 40))
    rot = Rotation.from_rotvec(np.cumsum(rng.normal(0, 0.2, (40, 3)), axis=0))
    t = np.cumsum(rng.normal(0, 0.1, (40, 3)), axis=0)
    at = np.concatenate([rng.uniform(times[0], times[-1], 500), [times[0] - 1, times[-1] + 1]])
    points = rng.normal(0, 10, (len(at), 3))
    out = interpolate_points(times, rot.as_matrix(), t, at, points)
    clamped = np.clip(at, times[0], times[-1])
    want = Slerp(times, rot)(clamped).apply(points)
    for k in range(3):
        want[:, k] += np.interp(clamped, times, t[:, k])
    np.testing.assert_allclose(out, want, atol=1e-9)
    one = interpolate_points(times[:1], rot.as_matrix()[:1], t[:1], at[:3], points[:3])
    np.testing.assert_allclose(one, rot[0].apply(points[:3]) + t[0], atol=1e-12)


def test_refine_rejects_bad_input() -> None:
    with pytest.raises(StageError, match="at least two scanner slices"):
        refine_trajectory(
            np.zeros((3, 3)),
            np.zeros(3),
            np.zeros(3, np.int64),
            np.zeros(1),
            np.eye(4)[None],
            RefineParams(),
        )
    with pytest.raises(StageError, match="not strictly increasing"):
        refine_trajectory(
            np.zeros((3, 3)),
            np.zeros(3),
            np.zeros(3, np.int64),
            np.zeros(2),
            np.repeat(np.eye(4)[None], 2, 0),
            RefineParams(),
        )
    for bad in (0.0, "fast"):
        with pytest.raises(StageError, match="step frequency"):
            refine_trajectory(
                np.zeros((3, 3)),
                np.zeros(3),
                np.array([0, 0, 1]),
                np.array([0.0, 1.0]),
                np.repeat(np.eye(4)[None], 2, 0),
                RefineParams(gait_step_hz=bad),  # type: ignore[arg-type]
            )


@pytest.mark.parametrize("value", [-1, 0, 7.5, "fast"])
def test_config_rejects_a_bad_step_frequency(value: object) -> None:
    with pytest.raises(ValueError, match="steps per second"):
        RefineConfig(gait_step_hz=value)


def test_yaml_defaults_match_the_model() -> None:
    path = Path(__file__).resolve().parents[2] / "configs" / "refine.yaml"
    data = yaml.safe_load(path.read_text())
    assert data == RefineConfig().model_dump()


def test_parameter_defaults_match_the_config() -> None:
    """`RefineParams` defaults equal the config's, and the stage's factory fills every field."""
    config = RefineConfig()
    for f in dataclasses.fields(RefineParams):
        assert f.default == getattr(config, f.name), f.name
    assert params_from(config, RefineParams) == RefineParams()
    stage_only = set(RefineConfig.model_fields) - {f.name for f in dataclasses.fields(RefineParams)}
    assert stage_only == {"figure_points"}  # the gates are the pipeline's gating section


def test_pcg_and_lu_agree_on_a_chain_with_links() -> None:
    rng = np.random.default_rng(4)
    n = 60
    eq = NormalEquations(n)
    lam = np.repeat((np.eye(6) * 100.0)[None], n - 1, axis=0)
    lo = np.arange(n - 1, dtype=np.int64)
    eq.add_links(lo, lo + 1, lam, rng.normal(size=(n - 1, 6)))
    a = rng.integers(0, n - 10, 40)
    G = rng.normal(size=(40, 6, 6))
    eq.add_links(a, a + 10, np.einsum("nij,nkj->nik", G, G), rng.normal(size=(40, 6)))
    _fix_first(eq)
    np.testing.assert_allclose(eq.solve("pcg", rtol=1e-12), eq.solve("lu"), atol=1e-7)


def test_blend_points_moves_each_point_by_the_blend_of_two_corrections() -> None:
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(7)
    R = Rotation.random(6, random_state=8).as_matrix()
    t = rng.normal(size=(6, 3))
    lo = rng.integers(0, 5, 200)
    alpha = rng.random(200)
    points = rng.normal(size=(200, 3)) * 10
    a = np.einsum("nij,nj->ni", R[lo], points) + t[lo]
    b = np.einsum("nij,nj->ni", R[lo + 1], points) + t[lo + 1]
    np.testing.assert_allclose(
        blend_points(R, t, lo, alpha, points), a + alpha[:, None] * (b - a), atol=1e-12
    )
