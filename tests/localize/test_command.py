"""``lasermap localize`` on a second walk of the simulated building: tracking from the true
start with the 3D and the 2D model (ATE against ground truth), a global start, the report
section, and bad inputs (one line, the documented exit code, nothing written)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from lasermap_cli.io.trajectories import read_tum
from tests.cli_runner import run_captured
from tests.localize.scenes import SecondWalk, planar_errors, rms, start_pose


def localize_args(walk: SecondWalk, map_file: Path, out: Path, *extra: str) -> list[str]:
    return [
        "localize",
        str(walk.log),
        "--map",
        str(map_file),
        "--rig",
        str(walk.log.parent / "gt_rig.yaml"),
        "--base-z",
        "1.3",
        "-o",
        str(out),
        *extra,
    ]


def init_option(walk: SecondWalk) -> str:
    x, y, yaw = start_pose(walk.survey)
    return f"{x},{y},{math.degrees(yaw)}"


@pytest.mark.parametrize(
    ("model", "ate_m", "yaw_deg"),
    [
        # measured 0.045 m and 0.74° (3D), 0.008 m and 0.10° (2D) on this walk
        ("3d", 0.05, 1.0),
        ("2d", 0.02, 0.5),
    ],
)
def test_tracking_from_the_true_start(
    model: str,
    ate_m: float,
    yaw_deg: float,
    walk: SecondWalk,
    map_file: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    args = localize_args(walk, map_file, tmp_path, "--init", init_option(walk), "--model", model)
    code, out, err = run_captured(args, capsys)
    assert code == 0, err
    assert "trajectory_localized.tum" in out
    estimate = read_tum(tmp_path / "trajectory_localized.tum")
    xy, yaw = planar_errors(estimate, walk.survey.gt_trajectory)
    assert len(estimate) >= 60  # 5 updates per second over 14 s
    assert rms(xy) <= ate_m and rms(yaw) <= yaw_deg, (rms(xy), rms(yaw))
    section = json.loads((tmp_path / "report.json").read_text())["localize"]
    assert section["model"] == model and section["motion"].startswith("wheel odometry")
    assert section["particles"]["tracking"] == 500 == section["particles"]["last"]
    assert len(section["per_update"]["ms"]) == len(estimate) == section["updates"]
    assert 0 < section["spread_m"]["median"] < 0.1
    assert section["real_time_factor"] > 1.0


def test_global_start_converges_with_the_2d_model(
    walk: SecondWalk, map_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = localize_args(walk, map_file, tmp_path, "--global", "--model", "2d")
    code, _, err = run_captured(args, capsys)
    assert code == 0, err
    estimate = read_tum(tmp_path / "trajectory_localized.tum")
    xy, _ = planar_errors(estimate, walk.survey.gt_trajectory)
    after = estimate.times >= estimate.times[0] + 10.0  # after 10 s of walking
    assert xy[after].max() < 0.5, xy[after].max()
    section = json.loads((tmp_path / "report.json").read_text())["localize"]
    assert section["particles"]["first"] == 5000 and section["particles"]["last"] == 500
    assert section["start"] == "global"


@pytest.mark.parametrize(
    ("extra", "code", "message"),
    [
        ([], 3, "either --init X,Y,YAW"),
        (["--init", "0,0,0", "--global"], 3, "either --init X,Y,YAW"),
        (["--init", "1,2"], 3, "--init takes X,Y,YAW"),
        (["--init", "0,0,0", "--model", "4d"], 4, "unknown --model '4d'"),
    ],
)
def test_bad_options(
    extra: list[str],
    code: int,
    message: str,
    walk: SecondWalk,
    map_file: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "out"
    got, _, err = run_captured(localize_args(walk, map_file, out, *extra), capsys)
    assert got == code and message in err and len(err.strip().splitlines()) == 1, err
    assert not (out / "trajectory_localized.tum").exists()


def test_a_folder_without_a_surfel_map(
    walk: SecondWalk, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    got, _, err = run_captured(localize_args(walk, tmp_path, out, "--init", "0,0,0"), capsys)
    assert got == 4 and "no surfel map" in err and "surfel-map" in err, err
    assert not out.exists()


def test_a_broken_surfel_map(
    walk: SecondWalk, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    broken = tmp_path / "surfels.ply"
    broken.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 9\n")
    got, _, err = run_captured(
        localize_args(walk, broken, tmp_path / "out", "--init", "0,0,0"), capsys
    )
    assert got == 4 and len(err.strip().splitlines()) == 1, err


def test_a_log_that_is_not_one(
    map_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "survey.bag"
    log.write_bytes(b"not a bag")
    args = [
        "localize",
        str(log),
        "--map",
        str(map_file),
        "--init",
        "0,0,0",
        "-o",
        str(tmp_path / "o"),
    ]
    got, _, err = run_captured(args, capsys)
    assert got == 2 and len(err.strip().splitlines()) == 1, err
