"""On a simulated survey: the profiler occupancy map against gt_occupancy, and `export-map` on a
survey folder (cloud, navigation map, dynamic removal, KITTI trajectory)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lasermap_cli.cloud import Cloud
from lasermap_cli.io.clouds import read_cloud, write_cloud
from lasermap_cli.io.grids import OccupancyGrid, read_map_server, write_map_server
from lasermap_cli.io.rig import write_rig
from lasermap_cli.io.trajectories import write_tum
from lasermap_cli.maps.compare import compare_grids
from lasermap_cli.maps.occupancy import profiler_occupancy
from lasermap_cli.simulate import SimulatedSurvey, preset_config, simulate_survey, write_survey
from tests.cli_runner import exit_code

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def survey() -> SimulatedSurvey:
    return simulate_survey(preset_config("tiny", seed=0))


@pytest.fixture(scope="module")
def gt_dir(survey: SimulatedSurvey, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sim")
    write_survey(survey, out, fmt="bag")
    return out


def cloud_of(survey: SimulatedSurvey) -> Cloud:
    """The scanner slices in the world with the true trajectory and rig (a perfect unwind)."""
    slices = survey.scanner_slices
    xyz = np.concatenate([s.xyz for s in slices])
    times = np.concatenate([s.time for s in slices])
    T = survey.gt_trajectory.interpolate_matrices(times, extrapolate=True)
    T = T @ survey.gt_rig.sensor("scanner").T_base_sensor
    world = np.einsum("nij,nj->ni", T[:, :3, :3], xyz) + T[:, :3, 3]
    return Cloud(
        world,
        times,
        np.concatenate([s.intensity for s in slices]),
        np.concatenate([np.full(len(s), i, np.int64) for i, s in enumerate(slices)]),
        np.concatenate([s.ring for s in slices]),
    )


@pytest.fixture(scope="module")
def survey_out(survey: SimulatedSurvey, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("out")
    write_cloud(out / "cloud.laz", cloud_of(survey))
    write_tum(out / "trajectory.tum", survey.gt_trajectory)
    write_rig(out / "rig.yaml", survey.gt_rig)
    return out


def mesh_distance(survey: SimulatedSurvey, points: np.ndarray) -> np.ndarray:
    import open3d as o3d

    vertices, triangles = survey.scene.mesh()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(triangles.astype(np.uint32))
    )
    query = o3d.core.Tensor(np.asarray(points, np.float32))
    return scene.compute_distance(query).numpy().astype(np.float64)


def test_profiler_occupancy_matches_ground_truth(
    survey: SimulatedSurvey, gt_dir: Path, tmp_path: Path
) -> None:
    gt = read_map_server(gt_dir / "gt_occupancy.yaml")
    states, counts = profiler_occupancy(
        survey.profiler_scans,
        survey.gt_trajectory,
        survey.gt_rig.sensor("profiler").T_base_sensor,
        resolution=0.05,
    )
    grid = OccupancyGrid(states, counts.resolution, (*counts.origin, 0.0))
    result = compare_grids(grid, gt)
    assert result.iou_occupied >= 0.85, result
    assert result.delta_percent <= 3.0, result
    # the command gives the same figures from the files
    ours = write_map_server(tmp_path / "ours.yaml", grid)
    assert exit_code(["compare-maps", str(ours), str(gt_dir / "gt_occupancy.yaml"), "--json"]) == 0


def test_compare_maps_cli_json(
    survey: SimulatedSurvey, gt_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gt_yaml = gt_dir / "gt_occupancy.yaml"
    assert exit_code(["compare-maps", str(gt_yaml), str(gt_yaml), "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["delta_percent"] == 0.0 and figures["iou_occupied"] == 1.0
    assert exit_code(["compare-maps", str(gt_yaml), str(gt_yaml)]) == 0
    assert "occupied IoU = 1.0000" in capsys.readouterr().out


def test_export_survey_folder(
    survey: SimulatedSurvey, survey_out: Path, gt_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from evo.tools import file_interface

    args = ["-q", "export-map", str(survey_out), "--format", "ply", "--occupancy"]
    args += ["--dynamic-removal", "--trajectory-format", "kitti"]
    assert exit_code(args) == 0
    out = capsys.readouterr().out
    assert "dynamic points removed" in out
    report = json.loads((survey_out / "report.json").read_text())["export"]
    counts = report["counts"]
    assert counts["output_points"] == counts["input_points"] - counts["dynamic_removed"]

    # dynamic removal: most off-scene points (people) go, the static scene stays
    before = read_cloud(survey_out / "cloud.laz")
    after = read_cloud(survey_out / "map.ply")
    d_before = mesh_distance(survey, before.xyz)
    d_after = mesh_distance(survey, after.xyz)
    off_before, off_after = int((d_before > 0.15).sum()), int((d_after > 0.15).sum())
    on_before, on_after = int((d_before < 0.05).sum()), int((d_after < 0.05).sum())
    assert off_before > 100
    assert off_after <= 0.6 * off_before, (off_before, off_after)
    assert on_after >= 0.99 * on_before, (on_before, on_after)

    # navigation map: loads as map_server; against the robot band's truth (the scene's surfaces
    # between step and robot height), not the profiler plane's gt_occupancy
    nav = read_map_server(survey_out / "occupancy.yaml")
    assert (survey_out / "occupancy.png").stat().st_size > 1000
    vertices, _ = survey.scene.mesh(cylinder_segments=8)
    band = survey.scene.band_truth(
        tuple(vertices[:, :2].min(axis=0) - 1.0),
        tuple(vertices[:, :2].max(axis=0) + 1.0),
        0.05,
        report["occupancy"]["floor_height"] + report["occupancy"]["step_height"],
        report["occupancy"]["floor_height"] + report["occupancy"]["robot_height"],
        survey.gt_trajectory.translations[:, :2],
    )
    result = compare_grids(nav, band, tolerance=0.1)
    assert result.occupied_precision >= 0.95, result  # its obstacles are real
    assert result.free_outside <= 0.02, result  # nothing free behind walls
    # the tiny survey's cloud leaves many band cells without a point (bench_maps.py: 0.99 on
    # the dense paper survey). With the people removed one point per cell counts: 0.53 here,
    # 0.45 with the two points a cell needs without dynamic removal
    assert result.occupied_recall_seen >= 0.5, result
    assert report["occupancy"]["floor_height"] == pytest.approx(0.0, abs=0.03)

    # trajectories load in evo
    kitti = file_interface.read_kitti_poses_file(str(survey_out / "trajectory_kitti.txt"))
    assert kitti.num_poses == len(survey.gt_trajectory)
    assert np.allclose(kitti.positions_xyz, survey.gt_trajectory.translations, atol=1e-6)
    times = np.loadtxt(survey_out / "trajectory_kitti_times.txt")
    assert np.allclose(times, survey.gt_trajectory.times, atol=1e-9)
    tum = file_interface.read_tum_trajectory_file(str(survey_out / "trajectory.tum"))
    assert tum.num_poses == len(survey.gt_trajectory)


def test_export_survey_folder_pcd_and_tum(
    survey: SimulatedSurvey, survey_out: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import open3d as o3d
    from evo.tools import file_interface

    args = ["-q", "export-map", str(survey_out), "-o", str(survey_out / "m.pcd")]
    assert exit_code([*args, "--trajectory-format", "tum", "--fields", "intensity,time"]) == 0
    tum = file_interface.read_tum_trajectory_file(str(survey_out / "trajectory_export.tum"))
    assert np.allclose(tum.timestamps, survey.gt_trajectory.times, atol=1e-6)
    pcd = o3d.t.io.read_point_cloud(str(survey_out / "m.pcd"))
    source = read_cloud(survey_out / "cloud.laz")
    assert np.abs(pcd.point.positions.numpy() - source.xyz).max() < 1e-4
    assert np.array_equal(pcd.point["time"].numpy()[:, 0], source.time)
    assert "slice" not in pcd.point


def test_dynamic_points_can_be_kept_classified_and_out_of_the_maps(
    survey: SimulatedSurvey, survey_out: Path, tmp_path: Path
) -> None:
    """``--dynamic-action classify`` writes every point, the dynamic ones with classification
    64, and draws the same navigation map as dropping them does."""
    import shutil

    import laspy

    maps = {}
    for action in ("drop", "classify"):
        folder = tmp_path / action
        shutil.copytree(survey_out, folder)
        out = folder / "all.las"
        args = ["-q", "export-map", str(folder), "-o", str(out), "--occupancy"]
        assert exit_code([*args, "--dynamic-removal", "--dynamic-action", action]) == 0
        counts = json.loads((folder / "report.json").read_text())["export"]["counts"]
        maps[action] = read_map_server(folder / "occupancy.yaml").data
        las = laspy.read(out)
        if action == "drop":
            assert len(las.points) == counts["input_points"] - counts["dynamic_removed"]
            continue
        assert len(las.points) == counts["input_points"]
        dynamic = np.asarray(las.classification) == 64
        assert dynamic.sum() == counts["dynamic_classified"] > 100
        d = mesh_distance(survey, np.column_stack([las.x, las.y, las.z]))
        # as dropping does (test_export_survey_folder): most people go, the scene stays
        assert dynamic[d > 0.15].mean() >= 0.4
        assert dynamic[d < 0.05].mean() <= 0.01
        assert (np.asarray(las.classification)[~dynamic] == 0).all()
    assert np.array_equal(maps["drop"], maps["classify"])
