"""The evaluation against ground truth reproduces errors of a known size."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lasermap_cli.errors import InputError
from lasermap_cli.evaluate import (
    calibration_errors,
    cloud_distances,
    evaluate_survey,
    read_cloud_sample,
    trajectory_errors,
    write_evaluation,
)
from lasermap_cli.geometry.trajectory import Trajectory

from . import synthetic


@pytest.fixture(scope="module")
def survey(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict[str, float]]:
    root = tmp_path_factory.mktemp("evaluate")
    synthetic.write_ground_truth(root / "gt")
    expected = synthetic.write_outputs(root / "out")
    return root / "out", root / "gt", expected


@pytest.fixture(scope="module")
def evaluation(survey: tuple[Path, Path, dict[str, float]]) -> dict[str, Any]:
    out, gt, _ = survey
    return evaluate_survey(out, gt, max_points=100_000)


def test_trajectory_ate_equals_the_noise(
    survey: tuple[Path, Path, dict[str, float]], evaluation: dict[str, Any]
) -> None:
    expected = survey[2]
    part = evaluation["trajectories"]["trajectory.tum"]
    assert part["status"] == "ok" and part["compared"] == "6 DoF"
    assert part["matched"] == part["poses"] == 798
    ate = part["umeyama"]["ape"]["translation_m"]["rmse"]
    # fitting 6 parameters to ~800 poses removes a negligible part of the noise
    assert ate == pytest.approx(expected["traj_rms"], rel=0.02)
    assert part["umeyama"]["alignment"]["method"] == "umeyama_se3"
    # the estimate's orientation is exact: rotation error only from the fitted alignment
    assert part["umeyama"]["ape"]["rotation_deg"]["rmse"] < 0.05
    # first-pose alignment: the first pose carries 2 cm noise, which tilts/shifts the rest a bit
    assert part["first_pose"]["ape"]["translation_m"]["rmse"] >= ate
    assert part["first_pose"]["ape"]["rotation_deg"]["max"] < 1e-6
    assert part["path_length_m"] == pytest.approx(27.2, abs=0.5)  # ellipse 5 × 3.5 m
    # RPE over 1 m: differences of two independent noisy positions, √2 × the noise
    assert part["rpe"]["delta"] == "1 m"
    assert part["rpe"]["translation_m"]["rmse"] == pytest.approx(
        math.sqrt(2) * expected["traj_rms"], rel=0.15
    )


def test_planar_trajectory_compares_x_y_yaw(
    survey: tuple[Path, Path, dict[str, float]], evaluation: dict[str, Any]
) -> None:
    part = evaluation["trajectories"]["trajectory_2d.tum"]
    assert part["status"] == "ok" and part["compared"] == "x, y, yaw"
    assert part["umeyama"]["alignment"]["method"] == "umeyama_se2"
    # the truth's bob, roll and pitch do not count; only the planar noise does
    assert part["umeyama"]["ape"]["translation_m"]["rmse"] == pytest.approx(
        survey[2]["traj_2d_rms"], rel=0.02
    )
    assert part["umeyama"]["ape"]["rotation_deg"]["rmse"] < 0.05
    # the alignment carries the height of base_link (1.3 m) for the unwound cloud
    assert part["umeyama"]["alignment"]["translation_m"][2] == pytest.approx(1.3 - 0.0, abs=0.01)


def test_cloud_distances_equal_the_noise(evaluation: dict[str, Any]) -> None:
    cloud = evaluation["clouds"]["cloud.laz"]
    assert cloud["status"] == "ok"
    assert cloud["points"] == 100_000 and cloud["total_points"] == 200_000
    assert "umeyama_se3 alignment of trajectory.tum" in cloud["frame"]
    sigma = synthetic.CLOUD_NOISE  # |N(0, σ)|: mean σ√(2/π), RMS σ, 95th pct 1.96σ
    assert cloud["rms_m"] == pytest.approx(sigma, rel=0.05)
    assert cloud["mean_m"] == pytest.approx(sigma * math.sqrt(2 / math.pi), rel=0.05)
    assert cloud["p95_m"] == pytest.approx(1.96 * sigma, rel=0.06)
    assert cloud["within_0.02m"] == pytest.approx(0.954, abs=0.01)

    unwound = evaluation["clouds"]["cloud_unwound.laz"]
    assert unwound["status"] == "ok"
    assert "umeyama_se2 alignment of trajectory_2d.tum" in unwound["frame"]
    sigma = synthetic.UNWOUND_NOISE
    # the planar alignment's height comes from the mean of a 1.25 cm bob: a few mm off at most
    assert unwound["rms_m"] == pytest.approx(sigma, rel=0.1)
    assert unwound["within_0.02m"] == pytest.approx(0.68, abs=0.04)


def test_calibration_error_per_sensor(evaluation: dict[str, Any]) -> None:
    calibration = evaluation["calibration"]
    assert calibration["status"] == "ok"
    scanner = calibration["sensors"]["scanner"]
    assert scanner["translation_mm"] == pytest.approx(5.0, abs=1e-3)
    assert scanner["rotation_deg"] == pytest.approx(synthetic.RIG_ERROR_DEG, abs=1e-5)
    assert scanner["translation_xyz_mm"] == pytest.approx([3.0, -4.0, 0.0], abs=1e-3)
    profiler = calibration["sensors"]["profiler"]
    assert profiler["translation_mm"] < 1e-3 and profiler["rotation_deg"] < 1e-5


def test_occupancy_in_the_world_frame(evaluation: dict[str, Any]) -> None:
    grid = evaluation["occupancy"]["map_2d.yaml"]
    assert grid["status"] == "ok"
    assert "alignment of trajectory_2d.tum" in grid["frame"]
    # the same cells, rotated into the map frame and back: nearest-neighbour resampling of a
    # grid turned by a few degrees shifts some wall cells by one
    assert grid["iou_occupied_tolerant"] > 0.97
    assert grid["iou_occupied"] > 0.6
    assert grid["delta_known_percent"] < 2.0


def test_missing_parts_are_listed(evaluation: dict[str, Any]) -> None:
    assert evaluation["occupancy"]["occupancy.yaml"]["status"] == "missing"
    assert evaluation["occupancy"]["occupancy.yaml"]["missing"][0].endswith("occupancy.yaml")
    names = {Path(m).name for m in evaluation["missing"]}
    assert names == {"occupancy.yaml"}


def test_evaluation_json_is_strict_json(tmp_path: Path, evaluation: dict[str, Any]) -> None:
    data = {**evaluation, "nan": float("nan"), "array": np.float32(1.5)}
    path = write_evaluation(tmp_path, data)
    loaded = json.loads(path.read_text())
    assert loaded["nan"] is None and loaded["array"] == 1.5
    assert loaded["trajectories"]["trajectory.tum"]["status"] == "ok"


def test_error_parts_do_not_stop_the_others(
    tmp_path: Path, survey: tuple[Path, Path, dict[str, float]]
) -> None:
    out, gt, _ = survey
    broken = tmp_path / "out"
    broken.mkdir()
    (broken / "trajectory.tum").write_text("1 2 3\n")
    (broken / "rig.yaml").write_bytes((out / "rig.yaml").read_bytes())
    result = evaluate_survey(broken, gt)
    assert result["trajectories"]["trajectory.tum"]["status"] == "error"
    assert "expected 8 columns, found 3" in result["trajectories"]["trajectory.tum"]["error"]
    assert result["calibration"]["status"] == "ok"
    assert result["clouds"]["cloud.laz"]["status"] == "missing"

    with pytest.raises(InputError, match="ground-truth folder not found"):
        evaluate_survey(out, tmp_path / "nowhere")


def test_first_pose_alignment_is_exact_without_noise() -> None:
    truth = synthetic.gt_trajectory()
    times = truth.times[10:-10:40]
    T = np.linalg.inv(truth.matrices()[0]) @ truth.interpolate_matrices(times)
    estimate = Trajectory.from_matrices(times, T)
    shifted = Trajectory(times + 0.0, estimate.rotations, estimate.translations)
    errors = trajectory_errors(shifted, truth)
    assert errors["first_pose"]["ape"]["translation_m"]["max"] < 1e-6
    assert errors["umeyama"]["ape"]["translation_m"]["max"] < 1e-6
    assert errors["first_pose"]["end_error_m"] < 1e-6


def test_time_association_errors() -> None:
    truth = synthetic.gt_trajectory()
    later = Trajectory(truth.times[:50] + 1000.0, truth.rotations[:50], truth.translations[:50])
    with pytest.raises(InputError, match=r"no poses of the estimate .* match the reference"):
        trajectory_errors(later, truth)


def test_read_cloud_sample_is_seeded(survey: tuple[Path, Path, dict[str, float]]) -> None:
    path = survey[0] / "cloud.laz"
    a, total = read_cloud_sample(path, max_points=1000, seed=3, chunk_points=30_000)
    b, _ = read_cloud_sample(path, max_points=1000, seed=3)
    c, _ = read_cloud_sample(path, max_points=1000, seed=4)
    assert total == 200_000 and a.shape == (1000, 3)
    np.testing.assert_allclose(a, b)  # same points whatever the chunking
    assert not np.allclose(a, c)
    full, _ = read_cloud_sample(path, max_points=10**7)
    assert len(full) == 200_000
    with pytest.raises(InputError, match="not a readable LAS/LAZ cloud"):
        bad = survey[0].parent / "bad.laz"
        bad.write_bytes(b"LASF" + b"\0" * 10)
        read_cloud_sample(bad)


def test_cloud_distances_of_exact_points() -> None:
    vertices, triangles = synthetic.scene_mesh()
    offset = np.array([500_000.0, 5_000_000.0, 300.0])  # georeferenced coordinates
    points = synthetic.sample_surface(vertices, triangles, 5000, 0.0, seed=0) + offset
    d = cloud_distances(points, vertices + offset, triangles)
    assert d["max_m"] < 1e-4 and d["within_0.02m"] == 1.0
    with pytest.raises(InputError, match="the cloud has no points"):
        cloud_distances(np.zeros((0, 3)), vertices, triangles)


def test_calibration_lists_unmatched_roles() -> None:
    rig = synthetic.gt_rig()
    other = rig.with_sensor("camera", rig.sensors["profiler"])
    result = calibration_errors(other, rig)
    assert result["only_in_estimate"] == ["camera"] and result["only_in_reference"] == []
    rotated = rig.with_sensor(
        "profiler",
        rig.sensors["profiler"].with_matrix(
            rig.sensors["profiler"].T_base_sensor
            @ np.block(
                [
                    [Rotation.from_euler("z", 2.0, degrees=True).as_matrix(), np.zeros((3, 1))],
                    [np.zeros((1, 3)), np.ones((1, 1))],
                ]
            )
        ),
    )
    e = calibration_errors(rotated, rig)["sensors"]["profiler"]
    assert e["rotation_deg"] == pytest.approx(2.0, abs=1e-6)
    assert e["rotation_rpy_deg"][2] == pytest.approx(2.0, abs=1e-4)


# ---------------------------------------------------------------------------------------------
# the command


def _cli(argv: list[str]) -> int:
    from lasermap_cli.cli import main

    with pytest.raises(SystemExit) as exit_:
        main(argv)
    return int(exit_.value.code or 0)


def test_cli_json_and_table(
    survey: tuple[Path, Path, dict[str, float]], capsys: pytest.CaptureFixture[str]
) -> None:
    out, gt, expected = survey
    assert (
        _cli(["evaluate", str(out), "--ground-truth", str(gt), "--json", "--max-points", "20000"])
        == 0
    )
    data = json.loads(capsys.readouterr().out)
    ate = data["trajectories"]["trajectory.tum"]["umeyama"]["ape"]["translation_m"]["rmse"]
    assert ate == pytest.approx(expected["traj_rms"], rel=0.02)
    assert json.loads((out / "evaluation.json").read_text()) == data

    assert _cli(["evaluate", str(out), "-g", str(gt), "--max-points", "20000"]) == 0
    text = capsys.readouterr().out
    assert "Trajectory" in text and "trajectory_2d.tum" in text and "scanner" in text
    assert "missing" in text and "gt_occupancy.yaml" in text


def test_cli_errors(
    tmp_path: Path, survey: tuple[Path, Path, dict[str, float]], capsys: pytest.CaptureFixture[str]
) -> None:
    _, gt, _ = survey
    empty = tmp_path / "empty"
    empty.mkdir()
    assert _cli(["evaluate", str(empty), "-g", str(gt)]) == InputError.exit_code
    assert f"nothing to evaluate in {empty}" in capsys.readouterr().err
    (empty / "rig.yaml").write_text("sensors: [1, 2]\n")
    assert _cli(["evaluate", str(empty), "-g", str(gt)]) == InputError.exit_code
    err = capsys.readouterr().err
    assert "1 part(s) could not be evaluated: rig.yaml:" in err
    assert (empty / "evaluation.json").is_file()


def test_rotation_ape_matches_evo() -> None:
    from evo.core.metrics import APE, PoseRelation

    from lasermap_cli.evaluate import _ape, _to_evo

    rng = np.random.default_rng(0)
    truth = synthetic.gt_trajectory()
    times = truth.times[::400]
    ref = Trajectory(times, truth.rotations[::400], truth.translations[::400])
    noisy = Trajectory(
        times,
        Rotation.from_rotvec(rng.normal(0, 0.02, (len(times), 3))) * ref.rotations,
        ref.translations,
    )
    ours = _ape(_to_evo(ref, "ref"), _to_evo(noisy, "est"))["rotation_deg"]
    metric = APE(PoseRelation.rotation_angle_deg)
    metric.process_data((_to_evo(ref, "ref"), _to_evo(noisy, "est")))
    assert ours["rmse"] == pytest.approx(float(np.sqrt(np.mean(metric.error**2))), rel=1e-9)
    assert ours["max"] == pytest.approx(float(np.max(metric.error)), rel=1e-9)
