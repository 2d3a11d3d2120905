"""Entropy calibration on a simulated survey: accuracy against the true rig, the cloud on the
scene, the entropy's behaviour, weak directions, and the `lasermap calibrate` command."""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lasermap_cli.calibration import (
    apply_parameters,
    calibrate_mount,
    neighbour_pairs,
    scanner_problem,
    select_queries,
    voxel_time_subset,
)
from lasermap_cli.calibration.calibrate import CalibrationParams, _Objective, map_points
from lasermap_cli.errors import StageError
from lasermap_cli.unwind import Gating, gate_mask
from tests.cli_runner import exit_code

ROTATION_TOL_DEG = 0.1
TRANSLATION_TOL_M = 0.005


@pytest.fixture(scope="module")
def survey() -> Any:
    from lasermap_cli.simulate import preset_config, simulate_survey

    # the committed sample's size: 40 s, 50 lines/s × 152 points, two people walking by
    return simulate_survey(preset_config("sample", seed=0))


@pytest.fixture(scope="module")
def problem(survey: Any) -> Any:
    xyz = np.concatenate([s.xyz for s in survey.scanner_slices])
    times = np.concatenate([s.time for s in survey.scanner_slices])
    keep, _, _ = gate_mask(xyz, Gating(min_range=0.5, max_range=60.0))
    T_guess = survey.guess_rig.sensor("scanner").T_base_sensor
    return scanner_problem(xyz[keep], times[keep], survey.gt_trajectory, T_guess)


@pytest.fixture(scope="module")
def result(problem: Any) -> Any:
    return calibrate_mount(problem)


def _truth_delta(survey: Any) -> dict[str, float]:
    """The parameter deltas that take the guess onto the true mount."""
    T = survey.gt_rig.sensor("scanner").T_base_sensor
    G = survey.guess_rig.sensor("scanner").T_base_sensor
    rotvec = Rotation.from_matrix(T[:3, :3] @ G[:3, :3].T).as_rotvec(degrees=True)
    d = T[:3, 3] - G[:3, 3]
    return {
        "x": d[0],
        "y": d[1],
        "z": d[2],
        "roll": rotvec[0],
        "pitch": rotvec[1],
        "yaw": rotvec[2],
    }


def test_recovers_the_rotation_and_observable_translation(survey: Any, result: Any) -> None:
    T = survey.gt_rig.sensor("scanner").T_base_sensor
    G = survey.guess_rig.sensor("scanner").T_base_sensor
    prior_error = np.degrees(Rotation.from_matrix(G[:3, :3] @ T[:3, :3].T).magnitude())
    assert prior_error > 1.0  # the /tf_static guess is degrees off
    error = np.degrees(Rotation.from_matrix(result.T_final[:3, :3] @ T[:3, :3].T).magnitude())
    assert error < ROTATION_TOL_DEG, error
    # the rig only yaws (plus a little sway): the scanner's height is not observable and held
    assert "z" in result.held
    assert result.T_final[2, 3] == pytest.approx(G[2, 3])
    for axis, name in enumerate("xyz"):
        if name not in result.held:
            assert abs(result.T_final[axis, 3] - T[axis, 3]) < TRANSLATION_TOL_M, name
    assert result.evaluations < 2000
    summary = result.summary()
    assert summary["held_at_prior"] == ["z"] and any(
        "held at the prior" in n for n in summary["notes"]
    )


def test_calibrated_cloud_lies_on_the_scene(survey: Any, result: Any) -> None:
    import open3d as o3d

    from lasermap_cli.cloud import Cloud
    from lasermap_cli.unwind import unwind_slices

    # The held height moves the whole cloud up or down, which no entropy can see; with the
    # prior's height the floor is off by the prior's error (2.5 cm here). Judge the calibrated
    # rig with its unobservable height set to the truth.
    T = result.T_final.copy()
    T_true = survey.gt_rig.sensor("scanner").T_base_sensor
    for axis, name in enumerate("xyz"):
        if name in result.held:
            T[axis, 3] = T_true[axis, 3]
    cloud = Cloud.concatenate(
        list(
            unwind_slices(survey.scanner_slices, survey.gt_trajectory, T, gating=Gating(0.5, 60.0))
        )
    )
    cloud = cloud.select(np.random.default_rng(0).choice(len(cloud), 60000, replace=False))
    verts, tris = survey.scene.mesh()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(verts.astype(np.float32)), o3d.core.Tensor(tris.astype(np.uint32))
    )
    d = scene.compute_distance(o3d.core.Tensor(cloud.xyz.astype(np.float32))).numpy()
    inliers = d < 0.10  # people walking by and spurious returns are off the static scene
    assert inliers.mean() > 0.9
    rms = float(np.sqrt(np.mean(d[inliers] ** 2)))
    assert rms < 1.5 * survey.config.scanner_noise, rms


def test_entropy_decreases_within_stages_and_across_the_schedule(
    survey: Any, problem: Any, result: Any
) -> None:
    for stage in result.stages:
        # within a round Powell never accepts a worse point; a new round redraws the pairs
        assert stage.entropy[-1] <= stage.entropy[0] + 1e-9
    # one fixed yardstick (finest σ, pairs drawn at the truth) evaluated after each stage
    truth = _truth_delta(survey)
    sigma = min(s.sigma for s in result.stages)
    objective = _yardstick(problem, truth, sigma)
    values = [objective.entropy({k: 0.0 for k in truth})]
    values += [objective.entropy({**dict.fromkeys(truth, 0.0), **s.values}) for s in result.stages]
    assert all(b <= a + 1e-6 for a, b in itertools.pairwise(values)), values
    assert values[-1] < values[0] - 0.5


def _yardstick(problem: Any, values: dict[str, float], sigma: float) -> Any:
    rng = np.random.default_rng(7)
    xyz = map_points(problem, values)
    queries = select_queries(xyz, 0.05, 10000, rng)
    ref = voxel_time_subset(xyz, problem.times, sigma, 1.0, rng)
    a, b, w = neighbour_pairs(
        xyz, problem.times, queries, ref, radius=3 * sigma, min_dt=1.0, max_neighbours=64, rng=rng
    )
    return _Objective(problem, a, b, w, sigma, len(queries), values, tuple(values))


def test_entropy_is_lowest_at_the_truth(survey: Any, problem: Any) -> None:
    truth = _truth_delta(survey)
    objective = _yardstick(problem, truth, 0.015)
    h_truth = objective.entropy(truth)
    steps = {"x": TRANSLATION_TOL_M, "y": TRANSLATION_TOL_M, "roll": ROTATION_TOL_DEG}
    steps |= {"pitch": ROTATION_TOL_DEG, "yaw": ROTATION_TOL_DEG}
    for name, step in steps.items():
        for sign in (-1.0, 1.0):
            moved = {**truth, name: truth[name] + sign * step}
            assert objective.entropy(moved) > h_truth, (name, sign)
    # and far lower than at the guess
    assert h_truth < objective.entropy(dict.fromkeys(truth, 0.0)) - 0.5


def test_parameter_errors_are_one_line(problem: Any) -> None:
    with pytest.raises(StageError, match=r"unknown calibration parameter\(s\) scale"):
        calibrate_mount(problem, CalibrationParams(parameters=("x", "scale")))
    with pytest.raises(StageError, match="no calibration parameters"):
        calibrate_mount(problem, CalibrationParams(parameters=()))
    T, shift = apply_parameters(np.eye(4), {"yaw": 90.0, "x": 1.0, "time_offset": 0.01})
    np.testing.assert_allclose(T[:3, :3] @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-12)
    assert T[0, 3] == 1.0 and shift == 0.01


def test_calibrate_command_writes_rig_report_and_figure(
    survey: Any, tmp_path: Path, capsys: Any
) -> None:
    from lasermap_cli.io.rig import read_rig
    from lasermap_cli.simulate import write_survey

    log = write_survey(survey, tmp_path / "survey", fmt="bag")
    traj = tmp_path / "survey" / "gt_trajectory.tum"
    quick = tmp_path / "quick.yaml"
    quick.write_text("sigmas: [0.2, 0.05]\nmax_queries: 3000\npool_points: 150000\n")
    out = tmp_path / "out" / "rig.yaml"
    argv = ["calibrate", str(log), "-t", str(traj), "-o", str(out), "--config", str(quick)]
    assert exit_code([*argv, "--params", "roll,pitch,yaw"]) == 0
    assert "evaluations" in capsys.readouterr().out
    rig = read_rig(out)
    assert set(rig.sensors) == {"profiler", "scanner"}
    assert rig.sensors["profiler"].translation == pytest.approx((0.12, 0.0, 0.08))
    T = survey.gt_rig.sensor("scanner").T_base_sensor
    got = rig.sensors["scanner"].T_base_sensor
    assert np.degrees(Rotation.from_matrix(got[:3, :3] @ T[:3, :3].T).magnitude()) < 0.3
    report = json.loads((out.parent / "report.json").read_text())["calibrate"]
    assert report["optimised"] == ["roll", "pitch", "yaw"]
    assert report["evaluations"] > 0 and report["stages"][0]["entropy"]
    assert (out.parent / "calibrate.png").stat().st_size > 10_000
    assert exit_code([*argv, "--params", "x,shear"]) != 0
    assert "unknown parameter(s) shear" in capsys.readouterr().err


def test_defaults_file_matches_the_model() -> None:
    from lasermap_cli.config.base import load_config
    from lasermap_cli.config.calibrate import CalibrateConfig

    path = Path(__file__).resolve().parents[2] / "configs" / "calibrate.yaml"
    assert load_config(CalibrateConfig, path) == CalibrateConfig()


def test_time_offset_between_the_sensors_is_recovered(survey: Any) -> None:
    # the scanner's clock runs 12 ms late: its stamps say t + 0.012 for a point taken at t
    xyz = np.concatenate([s.xyz for s in survey.scanner_slices])
    times = np.concatenate([s.time for s in survey.scanner_slices]) + 0.012
    keep, _, _ = gate_mask(xyz, Gating(min_range=0.5, max_range=60.0))
    T_true = survey.gt_rig.sensor("scanner").T_base_sensor
    late = scanner_problem(xyz[keep], times[keep], survey.gt_trajectory, T_true, time_margin=0.05)
    fit = calibrate_mount(
        late,
        CalibrationParams(parameters=("time_offset",), sigmas=(0.03, 0.015), max_queries=5000),
    )
    assert fit.time_offset == pytest.approx(-0.012, abs=0.002)
    assert fit.free == ("time_offset",)


@pytest.mark.slow
def test_actuated_lidar_log_calibrates_and_unwinds_through_the_commands(
    tmp_path: Path, capsys: Any
) -> None:
    import open3d as o3d

    from lasermap_cli.io.clouds import read_cloud
    from lasermap_cli.io.rig import read_rig, write_rig
    from lasermap_cli.simulate import preset_config, simulate_survey, write_survey

    survey = simulate_survey(
        preset_config("sample", variant="actuated", actuated_beams=271, people=0)
    )
    log = write_survey(survey, tmp_path / "survey", fmt="mcap")
    traj = tmp_path / "survey" / "gt_trajectory.tum"
    quick = tmp_path / "quick.yaml"
    quick.write_text("pool_points: 400000\nmax_queries: 6000\n")
    rig_out = tmp_path / "out" / "rig.yaml"
    # no --rig: the prior comes from /tf_static, the motor frame from /tf and /joint_states
    argv = ["calibrate", str(log), "-t", str(traj), "-o", str(rig_out), "--config", str(quick)]
    assert exit_code(argv) == 0, capsys.readouterr().err
    mount = read_rig(rig_out).sensor("actuated")
    T_true = survey.gt_rig.sensor("actuated").T_base_sensor
    T = mount.T_base_sensor
    assert np.degrees(Rotation.from_matrix(T[:3, :3] @ T_true[:3, :3].T).magnitude()) < 0.1
    assert np.abs(T[:2, 3] - T_true[:2, 3]).max() < TRANSLATION_TOL_M
    # unwind with the calibrated rig (its unobservable height set to the truth, see above)
    fixed = tmp_path / "fixed.yaml"
    T[2, 3] = T_true[2, 3]
    write_rig(fixed, read_rig(rig_out).with_sensor("actuated", mount.with_matrix(T)))
    cloud_path = tmp_path / "out" / "cloud.ply"
    argv = ["unwind", str(log), "-t", str(traj), "--rig", str(fixed), "-o", str(cloud_path)]
    assert exit_code(argv) == 0, capsys.readouterr().err
    cloud = read_cloud(cloud_path)
    xyz = cloud.xyz[np.random.default_rng(0).choice(len(cloud), 60000, replace=False)]
    verts, tris = survey.scene.mesh()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(verts.astype(np.float32)), o3d.core.Tensor(tris.astype(np.uint32))
    )
    d = scene.compute_distance(o3d.core.Tensor(xyz.astype(np.float32))).numpy()
    inliers = d < 0.10
    assert inliers.mean() > 0.9
    assert float(np.sqrt(np.mean(d[inliers] ** 2))) < 1.5 * survey.config.actuated_noise
