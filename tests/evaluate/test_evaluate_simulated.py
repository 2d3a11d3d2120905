"""Evaluation against the simulator's ground-truth files: perfect outputs score as perfect.

The scanner's own points, unwound with the true trajectory and rig, must lie on gt_scene.ply
within the range noise (except the people walking through); the guess rig's error is what
the simulator perturbed; the true grids score as identical, each against its own reference
(occupancy.yaml against gt_navigation, map_2d.yaml against gt_occupancy).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from lasermap_cli.cloud import Cloud
from lasermap_cli.evaluate import evaluate_survey
from lasermap_cli.geometry.se3 import invert
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.clouds import write_cloud
from lasermap_cli.io.rig import write_rig
from lasermap_cli.io.trajectories import write_tum

simulate = pytest.importorskip("lasermap_cli.simulate")


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, dict[str, Any]]:
    root = tmp_path_factory.mktemp("simulated")
    survey = simulate.simulate_survey(simulate.preset_config("tiny", seed=3))
    simulate.write_survey(survey, root / "gt", fmt="mcap")
    out = root / "out"
    out.mkdir()

    truth: Trajectory = survey.gt_trajectory
    T_world_map = truth.matrices()[0]  # the map frame: the first base_link pose
    times = truth.times[5:-5:20]
    T_map_base = invert(T_world_map) @ truth.interpolate_matrices(times)
    write_tum(out / "trajectory.tum", Trajectory.from_matrices(times, T_map_base))

    T_base_scanner = survey.gt_rig.sensor("scanner").T_base_sensor
    parts = []
    for s in survey.scanner_slices[::3]:
        T = invert(T_world_map) @ truth.interpolate_matrices(s.time) @ T_base_scanner
        parts.append(np.einsum("nij,nj->ni", T[:, :3, :3], s.xyz) + T[:, :3, 3])
    write_cloud(out / "cloud.laz", Cloud.from_xyz(np.concatenate(parts)), fields=())
    write_rig(out / "rig.yaml", survey.guess_rig)
    from lasermap_cli.io.grids import write_map_server
    from lasermap_cli.simulate.write import navigation_truth

    write_map_server(out / "occupancy.yaml", navigation_truth(survey))
    write_map_server(out / "map_2d.yaml", survey.gt_occupancy)
    return survey, evaluate_survey(out, root / "gt", max_points=100_000)


def test_true_outputs_score_as_true(simulated: tuple[Any, dict[str, Any]]) -> None:
    survey, result = simulated
    trajectory = result["trajectories"]["trajectory.tum"]
    assert trajectory["status"] == "ok"
    assert trajectory["umeyama"]["ape"]["translation_m"]["rmse"] < 1e-4
    assert trajectory["first_pose"]["ape"]["translation_m"]["max"] < 1e-4
    assert trajectory["first_pose"]["ape"]["rotation_deg"]["max"] < 1e-3

    cloud = result["clouds"]["cloud.laz"]
    assert cloud["status"] == "ok"
    noise = survey.config.scanner_noise  # range noise σ (people and mixed pixels are outliers)
    assert cloud["median_m"] < noise
    assert cloud["within_0.02m"] > 0.95


def test_guess_rig_error_is_the_perturbation(simulated: tuple[Any, dict[str, Any]]) -> None:
    survey, result = simulated
    calibration = result["calibration"]
    assert calibration["status"] == "ok"
    true = survey.gt_rig.sensor("scanner").T_base_sensor
    guess = survey.guess_rig.sensor("scanner").T_base_sensor
    moved_mm = 1000.0 * float(np.linalg.norm(guess[:3, 3] - true[:3, 3]))
    assert calibration["sensors"]["scanner"]["translation_mm"] == pytest.approx(moved_mm, abs=1e-3)
    assert calibration["sensors"]["scanner"]["rotation_deg"] > 0.0


def test_true_grid_is_identical(simulated: tuple[Any, dict[str, Any]]) -> None:
    for name, reference in (
        ("occupancy.yaml", "gt_navigation.yaml"),
        ("map_2d.yaml", "gt_occupancy.yaml"),
    ):
        grid = simulated[1]["occupancy"][name]
        assert grid["status"] == "ok" and grid["reference"] == reference
        assert grid["iou_occupied"] == pytest.approx(1.0)
        assert grid["delta_percent"] == pytest.approx(0.0)
        assert grid["occupied_recall"] == pytest.approx(1.0)
