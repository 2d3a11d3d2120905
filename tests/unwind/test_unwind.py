"""Unwinding: exactness of the pose grid, gating, time handling, streaming, accuracy on gt_scene,
the actuated lidar, and the `lasermap unwind` command."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lasermap_cli.cloud import Cloud
from lasermap_cli.geometry import Trajectory, from_rotation_translation, rpy_deg_to_rotation
from lasermap_cli.io.records import PointSlice
from lasermap_cli.unwind import (
    Gating,
    JointTrack,
    PoseGrid,
    UnwindStats,
    gate_mask,
    to_mount_frame,
    unwind_points,
    unwind_slices,
)
from tests.cli_runner import exit_code

T0 = 1_700_000_000.0


def _wobbly_trajectory(duration: float = 10.0, rate: float = 200.0) -> Trajectory:
    t = np.arange(0.0, duration, 1.0 / rate)
    yaw = 0.8 * t + 0.3 * np.sin(3.0 * t)  # up to ~1.7 rad/s
    rpy = np.column_stack([0.05 * np.sin(11.0 * t), 0.04 * np.sin(7.0 * t + 1.0), yaw])
    xyz = np.column_stack([np.cos(0.5 * t) * 5, np.sin(0.5 * t) * 3, 1.2 + 0.02 * np.sin(12 * t)])
    return Trajectory(T0 + t, Rotation.from_euler("xyz", rpy), xyz)


def _mesh_distance(mesh: tuple[np.ndarray, np.ndarray], xyz: np.ndarray) -> np.ndarray:
    import open3d as o3d

    verts, tris = mesh
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(verts, np.float32)), o3d.core.Tensor(np.asarray(tris, np.uint32))
    )
    return scene.compute_distance(o3d.core.Tensor(xyz.astype(np.float32))).numpy()


def test_pose_grid_matches_slerp_to_a_tenth_of_a_millimetre() -> None:
    traj = _wobbly_trajectory()
    T_bs = from_rotation_translation(rpy_deg_to_rotation([1.0, -20.0, 3.0]), [0.1, 0.02, 0.4])
    grid = PoseGrid.from_trajectory(traj, T_right=T_bs, dt=0.002)
    rng = np.random.default_rng(0)
    times = np.sort(rng.uniform(traj.start, traj.end, 20000))
    p = rng.normal(size=(len(times), 3))
    p *= 50.0 / np.linalg.norm(p, axis=1, keepdims=True)  # 50 m range
    exact = np.einsum(
        "nij,nj->ni", traj.interpolate_matrices(times) @ T_bs, np.c_[p, np.ones(len(p))]
    )
    got = grid.transform(times, p)
    assert np.abs(got - exact[:, :3]).max() < 1e-4
    assert grid.inside(
        np.array([traj.start - 1e-6, traj.start, traj.end, traj.end + 1e-6])
    ).tolist() == [
        False,
        True,
        True,
        False,
    ]


def test_gating_by_range_and_wrapping_blind_sector() -> None:
    az = np.radians(np.arange(-180, 180, 10.0))
    ranges = np.where(np.arange(len(az)) % 2 == 0, 5.0, 0.3)
    xyz = np.column_stack([ranges * np.cos(az), ranges * np.sin(az), np.zeros(len(az))])
    keep, d_range, d_blind = gate_mask(
        xyz, Gating(min_range=0.5, max_range=10.0, blind_sectors_deg=((150.0, -150.0),))
    )
    kept_az = np.degrees(az[keep])
    assert np.all(np.abs(kept_az) < 150.0)
    assert np.all(ranges[keep] == 5.0)
    assert d_range == int(np.sum(ranges < 0.5))
    assert d_blind == int(np.sum((ranges >= 0.5) & (np.abs(np.degrees(az)) >= 150.0)))
    assert keep.sum() + d_range + d_blind == len(xyz)


def test_absolute_times_stay_float64_and_outside_points_are_dropped() -> None:
    traj = _wobbly_trajectory(duration=2.0)
    n = 1000
    times = np.linspace(traj.start - 0.5, traj.end + 0.5, n)  # float64 absolute
    xyz = np.tile([3.0, 0.0, 0.0], (n, 1)).astype(np.float32)  # float32 like a decoder's
    stats = UnwindStats()
    cloud = unwind_points(xyz, times, np.arange(n), traj, np.eye(4), time_offset=0.001, stats=stats)
    inside = (times + 0.001 >= traj.start) & (times + 0.001 <= traj.end)
    assert cloud.time.dtype == np.float64 and cloud.xyz.dtype == np.float64
    np.testing.assert_array_equal(cloud.time, times[inside] + 0.001)
    assert stats.dropped_outside_trajectory == n - inside.sum() == n - len(cloud)
    assert stats.points_in == n and stats.points_out == len(cloud)


def test_streaming_equals_one_batch_and_counts_slices() -> None:
    traj = _wobbly_trajectory(duration=3.0)
    rng = np.random.default_rng(1)
    slices = []
    for k in range(300):
        m = int(rng.integers(50, 120))
        t = traj.start + 0.005 + k * 0.0099 + np.arange(m) * 1e-5
        slices.append(
            PointSlice(
                float(t[0]),
                "scanner",
                rng.normal(size=(m, 3)) * 10,
                rng.uniform(0, 100, m).astype(np.float32),
                t,
                np.arange(m, dtype=np.int32),
            )
        )
    T_bs = from_rotation_translation(rpy_deg_to_rotation([0, 10, 0]), [0.0, 0.0, 0.3])
    stats = UnwindStats()
    parts = list(
        unwind_slices(
            slices, traj, T_bs, gating=Gating(min_range=1.0), batch_points=5000, stats=stats
        )
    )
    assert len(parts) > 3
    whole = Cloud.concatenate(parts)
    xyz = np.concatenate([s.xyz for s in slices])
    t = np.concatenate([s.time for s in slices])
    index = np.repeat(np.arange(len(slices)), [len(s) for s in slices])
    ref = unwind_points(xyz, t, index, traj, T_bs, gating=Gating(min_range=1.0))
    np.testing.assert_allclose(whole.xyz, ref.xyz, atol=1e-9)
    np.testing.assert_array_equal(whole.slice_index, ref.slice_index)
    assert stats.slices == len(slices) and stats.points_in == len(xyz)
    assert stats.points_out + stats.dropped_range == len(xyz)


@pytest.fixture(scope="module")
def tiny() -> Any:
    from lasermap_cli.simulate import preset_config, simulate_survey

    return simulate_survey(preset_config("tiny", seed=3))


def test_unwound_cloud_lies_on_the_scene_with_the_true_rig(tiny: Any) -> None:
    T_bs = tiny.gt_rig.sensor("scanner").T_base_sensor
    cloud = Cloud.concatenate(
        list(unwind_slices(tiny.scanner_slices, tiny.gt_trajectory, T_bs, gating=Gating(0.5, 60.0)))
    )
    d = _mesh_distance(tiny.scene.mesh(), cloud.xyz)
    inliers = d < 0.10  # people and spurious returns are not on the static scene
    assert inliers.mean() > 0.9
    rms = float(np.sqrt(np.mean(d[inliers] ** 2)))
    assert rms < 1.5 * tiny.config.scanner_noise, rms
    # the guess (/tf_static) is visibly worse
    T_guess = tiny.guess_rig.sensor("scanner").T_base_sensor
    blurred = Cloud.concatenate(
        list(unwind_slices(tiny.scanner_slices, tiny.gt_trajectory, T_guess))
    )
    d_guess = _mesh_distance(tiny.scene.mesh(), blurred.xyz)
    assert np.median(d_guess) > 2 * np.median(d)


def test_actuated_lidar_unwinds_onto_the_scene() -> None:
    from lasermap_cli.simulate import preset_config, simulate_survey

    survey = simulate_survey(
        preset_config(
            "tiny", seed=2, variant="actuated", duration=6.0, actuated_beams=271, people=0
        )
    )
    from lasermap_cli.io.sensors import JointMotion, ResolvedScanner

    mount = survey.gt_rig.sensor("actuated")
    assert mount.actuation is not None
    track = JointTrack.from_samples(survey.joint_states, "tilt_joint")
    scanner = ResolvedScanner(
        role="actuated",
        topic="/tilt/scan",
        kind="laserscan",
        frame="tilt_laser",
        mount=mount,
        messages=len(survey.actuated_scans),
        source="rig",
        motion=JointMotion(track, "tilt_joint", "/joint_states", (1.0, 0.0, 0.0)),
        T_moving_laser=mount.actuation.T_moving_laser,
    )
    # what the stage does per batch: the laser's returns, gated, through the motor and the mount
    xyz, t = [], []
    for scan in survey.actuated_scans:
        ok = scan.valid
        r, a = scan.ranges[ok].astype(np.float64), scan.angles[ok]
        xyz.append(np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros(len(r))]))
        t.append(scan.beam_times[ok])
    points, times = np.concatenate(xyz), np.concatenate(t)
    keep, _, _ = gate_mask(points, Gating(0.3))
    in_mount, covered = to_mount_frame(scanner, points[keep], times[keep])
    grid = PoseGrid.from_trajectory(survey.gt_trajectory, T_right=scanner.T_base_mount, dt=0.002)
    stats = UnwindStats()
    cloud = unwind_points(
        in_mount[covered],
        times[keep][covered],
        np.zeros(int(covered.sum()), np.int64),
        grid,
        None,
        stats=stats,
    )
    stats.points_in = len(points)
    assert len(cloud) > 0.8 * stats.points_in
    d = _mesh_distance(survey.scene.mesh(), cloud.xyz)
    inliers = d < 0.10
    assert inliers.mean() > 0.9
    assert float(np.sqrt(np.mean(d[inliers] ** 2))) < 1.5 * survey.config.actuated_noise


def test_unwind_command_writes_the_cloud_and_report(tiny: Any, tmp_path: Path, capsys: Any) -> None:
    from lasermap_cli.io.clouds import read_cloud
    from lasermap_cli.io.rig import write_rig
    from lasermap_cli.io.trajectories import write_tum
    from lasermap_cli.simulate import write_survey

    log = write_survey(tiny, tmp_path / "survey", fmt="mcap")
    traj = tmp_path / "survey" / "gt_trajectory.tum"
    rig = write_rig(tmp_path / "gt_rig.yaml", tiny.gt_rig)
    out = tmp_path / "out" / "cloud_unwound.laz"
    assert exit_code(["unwind", str(log), "-t", str(traj), "--rig", str(rig), "-o", str(out)]) == 0
    assert "points/s" in capsys.readouterr().out
    cloud = read_cloud(out)
    report = json.loads((out.parent / "report.json").read_text())["unwind"]
    assert len(cloud) == report["points_out"] > 0.9 * report["points_in"]
    assert report["points_in"] == sum(len(s) for s in tiny.scanner_slices)
    assert cloud.time.min() > 1e9 and np.all(np.diff(cloud.time) >= -0.02)  # absolute log times
    d = _mesh_distance(tiny.scene.mesh(), cloud.xyz)
    assert np.median(d) < 0.01
    # a trajectory that misses the log: every point dropped, one clear error line
    shifted = tmp_path / "late.tum"
    late = tiny.gt_trajectory
    write_tum(shifted, Trajectory(late.times + 1000.0, late.rotations, late.translations))
    code = exit_code(["unwind", str(log), "-t", str(shifted), "-o", str(tmp_path / "x.laz")])
    assert code != 0
    assert "within the trajectory's time span" in capsys.readouterr().err
    assert not (tmp_path / "x.laz").exists()
    assert exit_code(["unwind", str(log), "-t", str(traj), "-o", str(tmp_path / "x.xyz")]) != 0
    assert "unknown cloud format" in capsys.readouterr().err


def test_defaults_file_matches_the_model() -> None:
    from lasermap_cli.config.base import load_config
    from lasermap_cli.config.unwind import UnwindConfig

    path = Path(__file__).resolve().parents[2] / "configs" / "unwind.yaml"
    assert load_config(UnwindConfig, path) == UnwindConfig()
