"""Accuracy on the simulator's `sample` survey (40 s walk through corridors and rooms, people)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lasermap_cli.simulate import SimulatedSurvey, preset_config, simulate_survey
from lasermap_cli.slam2d import base_trajectory, profiler_start_pose, run_slam2d
from lasermap_cli.slam2d.slam import Slam2dResult


@pytest.fixture(scope="module", params=[0, 1])
def survey(request: pytest.FixtureRequest) -> SimulatedSurvey:
    # The profiler is all slam2d reads: keep the 3D scanner minimal to save time. The walk
    # starts from standstill in a corridor whose axis only a few far returns observe, while two
    # people walk about. Seed 0 is the case that failed before the dynamic-object rejection
    # (ICP followed a person along the corridor: 11 cm ATE, 0.5 m from the first pose).
    return simulate_survey(
        preset_config(
            "sample",
            seed=request.param,
            scanner_slice_rate=1.0,
            scanner_beams=2,
            occupancy_scan_step=50,
        )
    )


@pytest.fixture(scope="module")
def result(survey: SimulatedSurvey) -> Slam2dResult:
    T_bp = survey.gt_rig.sensor("profiler").T_base_sensor
    return run_slam2d(survey.profiler_scans, initial_pose=profiler_start_pose(T_bp))


@pytest.mark.slow
def test_sample_survey_ate_and_yaw_against_ground_truth(
    survey: SimulatedSurvey, result: Slam2dResult
) -> None:
    T_bp = survey.gt_rig.sensor("profiler").T_base_sensor
    est = base_trajectory(result.times, result.poses, T_bp)
    gt = survey.gt_trajectory.interpolate_matrices(est.times, extrapolate=True)
    # aligned by the first pose: the map frame is base_link's first pose, as gt's world frame
    T0 = gt[0]
    err_xy = est.translations[:, :2] - gt[:, :2, 3]
    err_xy -= est.translations[0, :2] - T0[:2, 3]
    ate = float(np.sqrt(np.mean(np.sum(err_xy**2, axis=1))))
    yaw_gt = np.arctan2(gt[:, 1, 0], gt[:, 0, 0])
    yaw_est = est.rotations.as_euler("xyz")[:, 2]
    dyaw = np.mod(yaw_est - yaw_gt + math.pi, 2 * math.pi) - math.pi
    dyaw -= dyaw[0]
    yaw_rmse = math.degrees(float(np.sqrt(np.mean(dyaw**2))))
    assert survey.config.people >= 2, "the case pinned is the one with people walking about"
    assert all(s.matched for s in result.status)
    assert result.loops, "the walk returns to its start: a loop must close"
    assert ate <= 0.03, f"ATE {ate:.4f} m"
    assert yaw_rmse <= 0.5, f"yaw RMSE {yaw_rmse:.3f} deg"
    # planar output: z = 0, roll = pitch = 0
    assert np.all(est.translations[:, 2] == 0.0)
    assert np.allclose(est.rotations.as_euler("xyz")[:, :2], 0.0, atol=1e-9)
