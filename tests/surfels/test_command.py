"""``lasermap surfel-map`` on a survey folder and a cloud file, and its bad inputs: one line,
the documented exit code, nothing written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lasermap_cli.cloud import Cloud
from lasermap_cli.io.clouds import read_cloud, write_cloud
from lasermap_cli.io.grids import read_map_server
from lasermap_cli.io.surfels import read_surfels
from lasermap_cli.io.trajectories import write_tum
from lasermap_cli.surfels import SurfelMap, build_surfel_map
from tests.cli_runner import run_captured
from tests.surfels.synthetic import SyntheticSurvey


@pytest.fixture(scope="module")
def survey_dir(room: SyntheticSurvey, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("survey")
    n = len(room.points)
    cloud = Cloud(
        room.points,
        room.time,
        np.zeros(n, np.float32),
        np.zeros(n, np.int64),
        np.zeros(n, np.int32),
    )
    write_cloud(out / "cloud.laz", cloud)
    write_tum(out / "trajectory.tum", room.trajectory)
    return out


def test_survey_folder(
    survey_dir: Path,
    room: SyntheticSurvey,
    room_surfels: SurfelMap,
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, out, err = run_captured(
        ["-q", "surfel-map", str(survey_dir), "--nav-map", str(survey_dir / "nav")], capsys
    )
    assert code == 0, err
    assert "surfels of" in out and "navigation map" in out
    assert "no rig given" in err  # the scanner taken at base_link, said once
    surfels = read_surfels(survey_dir / "surfels.ply")
    # the surfels of the points as the LAZ holds them (0.1 mm), seen from the true poses
    expected = build_surfel_map(read_cloud(survey_dir / "cloud.laz").xyz, room.origins)
    assert len(surfels) == len(expected)
    np.testing.assert_allclose(surfels.mean, expected.mean, atol=1e-9)
    np.testing.assert_array_equal(surfels.view_mask, expected.view_mask)
    assert abs(len(surfels) - len(room_surfels)) <= 0.01 * len(room_surfels)
    grid = read_map_server(survey_dir / "nav.yaml")
    assert grid.resolution == pytest.approx(0.05)
    assert (grid.data == 0).sum() > 10_000
    assert (survey_dir / "nav.png").is_file()


def test_cloud_file_with_trajectory_and_voxel(
    survey_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s.ply"
    args = ["surfel-map", str(survey_dir / "cloud.laz"), "-o", str(out), "--voxel", "0.2"]
    code, _, err = run_captured([*args, "-t", str(survey_dir / "trajectory.tum")], capsys)
    assert code == 0, err
    assert read_surfels(out).voxel_size == 0.2


def _single_error(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("lasermap: error: "), err
    return lines[0]


def test_bad_inputs(survey_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cases = [
        (["surfel-map", str(tmp_path / "nothing")], 4, "no such survey folder or cloud file"),
        (["surfel-map", str(tmp_path)], 4, "holds no cloud"),
        (["surfel-map", str(survey_dir / "cloud.laz")], 4, "pass --trajectory"),
        (
            ["surfel-map", str(survey_dir), "-t", str(tmp_path / "missing.tum")],
            4,
            "trajectory file not found",
        ),
        (["surfel-map", str(survey_dir), "-o", str(tmp_path)], 6, "is a folder"),
        (["surfel-map", str(survey_dir), "--voxel", "0"], 2, "--voxel"),
    ]
    for argv, code, message in cases:
        got, _, err = run_captured(argv, capsys)
        assert got == code, (argv, err)
        assert message in _single_error(err), (argv, err)
    assert not list(tmp_path.glob("*.ply"))


def test_empty_cloud_and_foreign_times(
    survey_dir: Path, room: SyntheticSurvey, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    empty = tmp_path / "empty.ply"
    empty.write_bytes(
        b"ply\nformat binary_little_endian 1.0\nelement vertex 0\n"
        b"property double x\nproperty double y\nproperty double z\nend_header\n"
    )
    traj = str(survey_dir / "trajectory.tum")
    code, _, err = run_captured(["surfel-map", str(empty), "-t", traj], capsys)
    assert code == 4 and "holds no points" in _single_error(err)
    other = tmp_path / "other.laz"  # times of another day: the trajectory does not fit
    write_cloud(other, Cloud(room.points[:1000], room.time[:1000] + 86_400.0, *_zeros(1000)))
    code, _, err = run_captured(["surfel-map", str(other), "-t", traj], capsys)
    assert code == 4 and "outside the trajectory" in _single_error(err)
    broken = tmp_path / "broken.laz"
    broken.write_bytes(b"LASF" + bytes(300))
    code, _, err = run_captured(["surfel-map", str(broken), "-t", traj], capsys)
    assert code == 4 and "not a readable LAZ cloud" in _single_error(err)
    assert not list(tmp_path.glob("*surfels*"))


def _zeros(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return np.zeros(n, np.float32), np.zeros(n, np.int64), np.zeros(n, np.int32)
