"""`lasermap export-map --occupancy3d --floor-ceiling` on a survey folder of the small room:
the files are written, read back and say what the room is."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lasermap_cli.cloud import Cloud
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.clouds import write_cloud
from lasermap_cli.io.height_grids import read_height_grid
from lasermap_cli.io.trajectories import write_tum
from lasermap_cli.io.voxels import read_voxels_npz
from lasermap_cli.maps.occupancy3d import FREE, OCCUPIED, UNKNOWN
from tests.cli_runner import exit_code

from .test_occupancy3d import SENSOR, room, scan


@pytest.fixture()
def survey(tmp_path: Path) -> Path:
    points, _ = scan(room())
    n = len(points)
    times = 100.0 + np.linspace(0.0, 1.0, n)
    cloud = Cloud(
        points, times, np.zeros(n, np.float32), np.zeros(n, np.int64), np.zeros(n, np.int32)
    )
    write_cloud(tmp_path / "cloud.laz", cloud)
    poses = Trajectory(np.array([99.0, 102.0]), Rotation.identity(2), np.tile(SENSOR, (2, 1)))
    write_tum(tmp_path / "trajectory.tum", poses)
    return tmp_path


def test_writes_the_3d_grid_and_the_floor_and_ceiling(
    survey: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["-q", "export-map", str(survey), "--occupancy3d", "--floor-ceiling", "--voxel3d", "0.1"]
    assert exit_code(args) == 0
    out = capsys.readouterr().out
    assert "wrote 3D occupancy" in out and "wrote floor and ceiling grids" in out
    for name in ("occupancy3d.bt", "occupancy3d.npz", "occupancy3d_occupied.ply"):
        assert (survey / name).stat().st_size > 100, name
    grid = read_voxels_npz(survey / "occupancy3d.npz")

    def state(*xyz: float) -> int:
        i, j, k = grid.index(np.array([xyz]))[0]
        return int(grid.state[i, j, k])

    assert state(3.05, 2.0, 0.55) == OCCUPIED and state(2.0, 2.0, 0.5) == FREE
    assert state(3.55, 2.0, 0.35) == UNKNOWN
    floor, resolution, origin = read_height_grid(survey / "floor.yaml")
    ceiling, _, _ = read_height_grid(survey / "ceiling.yaml")
    row, col = int((2.0 - origin[1]) / resolution), int((2.0 - origin[0]) / resolution)
    assert floor[row, col] == pytest.approx(0.0, abs=0.02)
    assert ceiling[row, col] == pytest.approx(2.5, abs=0.02)
    report = json.loads((survey / "report.json").read_text())
    section = report["export"]
    assert section["occupancy3d"]["occupied"] == int((grid.state == OCCUPIED).sum())


def test_a_grid_too_large_is_refused_before_any_work(survey: Path) -> None:
    from lasermap_cli.config.export import ExportConfig
    from lasermap_cli.errors import ExportError
    from lasermap_cli.stages.export import export

    config = ExportConfig(
        occupancy3d=True, occupancy3d_resolution=0.01, occupancy3d_max_voxels=1000
    )
    with pytest.raises(
        ExportError, match=r"would hold [\d,]+ voxels .*raise occupancy3d_resolution"
    ):
        export(survey, config, write_points=False)
    assert not (survey / "occupancy3d.npz").exists()


def test_no_trajectory_is_one_input_error(survey: Path) -> None:
    from lasermap_cli.config.export import ExportConfig
    from lasermap_cli.errors import InputError
    from lasermap_cli.stages.export import export

    (survey / "trajectory.tum").unlink()
    with pytest.raises(InputError, match="needs the survey trajectory"):
        export(survey, ExportConfig(occupancy3d=True), write_points=False)


def test_format_octomap_writes_only_the_3d_grid(
    survey: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert exit_code(["-q", "export-map", str(survey), "--format", "octomap"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("wrote 3D occupancy") and "points to" not in out
    assert (survey / "occupancy3d.bt").is_file() and not list(survey.glob("map.*"))


def test_one_band_point_is_an_obstacle_once_the_people_are_removed() -> None:
    """occupancy_min_points left unset: 2 (a passer-by's stray point is no wall) unless
    dynamic removal took the people out first, then 1 (a sparse cloud gives many wall and
    table cells a single point); a value given is kept."""
    from lasermap_cli.config.export import ExportConfig

    assert ExportConfig().obstacle_min_points == 2
    assert ExportConfig(dynamic_removal=True).obstacle_min_points == 1
    assert ExportConfig(dynamic_removal=True, occupancy_min_points=3).obstacle_min_points == 3
