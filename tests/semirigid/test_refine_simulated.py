"""Accuracy of the refinement on a simulated walking survey, against the simulator's ground truth.

Start: the planar trajectory (gt x, y, yaw with a slam2d-like smooth error of ≤ 1.5 cm / 0.2°,
z constant, roll = pitch = 0) and the true rig; the cloud of that start shows the gait's bob,
sway and nod as doubled walls and a wavy floor. Distances to the gt mesh count static structure
only (points within 0.3 m of it; the people walking by are farther). Poses are compared in the
gt frame after the SE(3) Umeyama alignment `lasermap evaluate` makes (`Problem.in_world`).

The issue's targets are asserted as written: ≤ 1 cm RMS to the surfaces, ATE ≤ 2 cm and a 3×
lower RMS in ``test_issue_targets``; rotation RMSE ≤ 0.3° in ``test_issue_rotation_target``.
"""

from __future__ import annotations

import numpy as np
import pytest

from lasermap_cli.semirigid import RefineParams, RefineResult, refine_trajectory

from .conftest import Problem


@pytest.fixture(scope="module")
def refined(sample_problem: Problem) -> RefineResult:
    p = sample_problem
    return refine_trajectory(p.points_base, p.times, p.node, p.node_times, p.planar, RefineParams())


@pytest.mark.slow
def test_refinement_makes_the_cloud_agree_with_the_scene(
    sample_problem: Problem, refined: RefineResult
) -> None:
    p = sample_problem
    before = p.surface_rms(p.planar)
    after = p.surface_rms(refined.poses)
    truth = p.surface_rms(p.truth)
    ate_before, rot_before = p.ate(p.planar)
    ate_after, rot_after = p.ate(refined.poses)
    print(
        f"surface RMS {before * 1000:.1f} → {after * 1000:.1f} mm (gt poses {truth * 1000:.1f}); "
        f"ATE {ate_before * 1000:.1f} → {ate_after * 1000:.1f} mm, "
        f"rotation {rot_before:.2f} → {rot_after:.2f}°"
    )
    # what the refinement reaches today (sample survey, seed 3): surface RMS 46.2 → 9.1 mm,
    # ATE 11.6 → 8.7 mm, rotation RMSE 1.48 → 0.82°
    assert after < before / 3.0
    assert after < 0.012
    assert ate_after < 0.02
    assert rot_after < 0.7 * rot_before
    # the pair residuals fall with every iteration's re-pairing and the solve converges
    rms = [it.rms_m for it in refined.iterations if it.stage == "semirigid"]
    assert rms[-1] < 0.5 * rms[0]
    assert refined.iterations[-1].max_step_m < refined.iterations[0].max_step_m
    assert refined.floor_height is not None and abs(refined.floor_height) < 0.01
    # people walking by are down-weighted, not matched
    assert 0.0 < refined.iterations[-1].downweighted < 0.5


@pytest.mark.slow
def test_refinement_stops_when_the_residuals_stop_falling(
    sample_problem: Problem, refined: RefineResult
) -> None:
    """The default run converges before its iteration budget; a coarse ``rms_tolerance``
    stops after the first re-pairing (the first step halves the pair RMS, no more)."""
    assert refined.converged and len(refined.iterations) < 10
    p = sample_problem
    coarse = refine_trajectory(
        p.points_base, p.times, p.node, p.node_times, p.planar, RefineParams(rms_tolerance=0.6)
    )
    rms = [it.rms_m for it in coarse.iterations]
    assert coarse.converged and len(rms) == 2
    assert rms[1] > 0.4 * rms[0]


@pytest.mark.slow
def test_issue_targets(sample_problem: Problem, refined: RefineResult) -> None:
    p = sample_problem
    before = p.surface_rms(p.planar)
    after = p.surface_rms(refined.poses)
    ate, _ = p.ate(refined.poses)
    assert after <= 0.01
    assert after <= before / 3.0
    assert ate <= 0.02


@pytest.mark.slow
def test_issue_rotation_target(sample_problem: Problem, refined: RefineResult) -> None:
    """The issue's rotation RMSE (the gait prior carries the sway and nod where the scan
    line cannot see them; 0.82° without it) and the step frequency it found (1.9 Hz)."""
    _, rot = sample_problem.ate(refined.poses)
    assert rot <= 0.3
    assert refined.gait_step_hz == pytest.approx(1.9, abs=0.05)


@pytest.mark.slow
def test_sections_first_then_the_semirigid_solve(sample_problem: Problem) -> None:
    """With LUM over the sections before the semi-rigid solve (and the floor linked to the
    sections): both stages run and the cloud ends as close to the surfaces."""
    p = sample_problem
    result = refine_trajectory(
        p.points_base,
        p.times,
        p.node,
        p.node_times,
        p.planar,
        RefineParams(section_iterations=2),
    )
    stages = [it.stage for it in result.iterations]
    assert stages[:2] == ["sections", "sections"] and stages[-1] == "semirigid"
    assert result.iterations[0].ground_pairs > 0
    assert p.surface_rms(result.poses) <= 0.01


@pytest.mark.slow
def test_a_survey_without_revisits_does_not_get_worse(sample_problem: Problem) -> None:
    """The first 14 s only: walking on, never back (pairs only between head sweeps)."""
    p = sample_problem
    n = int(np.searchsorted(p.node_times, p.node_times[0] + 14.0))
    keep = p.node < n
    sub = Problem(
        p.survey,
        p.points_base[keep],
        p.times[keep],
        p.node[keep],
        p.node_times[:n],
        p.truth[:n],
        p.planar[:n],
        p.scene,
    )
    result = refine_trajectory(
        sub.points_base, sub.times, sub.node, sub.node_times, sub.planar, RefineParams()
    )
    before, after = sub.surface_rms(sub.planar), sub.surface_rms(result.poses)
    print(
        f"no revisit: {result.iterations[-1].links} links, RMS {before * 1000:.1f} → {after * 1000:.1f} mm"
    )
    assert result.iterations[-1].links > 0
    assert after <= before
