"""The simulated survey: determinism, gait, geometry against the scene, extrinsics, readers."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lasermap_cli.errors import ConfigError, ExportError
from lasermap_cli.io.rig import read_rig
from lasermap_cli.io.trajectories import read_tum
from lasermap_cli.simulate import SimulatedSurvey, preset_config, simulate_survey, write_survey

Distance = Callable[[np.ndarray], np.ndarray]


def _profiler_points_world(survey: SimulatedSurvey, rig_role: str = "profiler") -> np.ndarray:
    T_bp = survey.gt_rig.sensor(rig_role).T_base_sensor
    points, times = [], []
    for scan in survey.profiler_scans:
        ok = scan.valid
        a, r = scan.angles[ok], scan.ranges[ok].astype(np.float64)
        points.append(np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros(len(r))]))
        times.append(scan.beam_times[ok])
    p, t = np.concatenate(points), np.concatenate(times)
    T = survey.gt_trajectory.interpolate_matrices(t) @ T_bp
    return np.einsum("nij,nj->ni", T[:, :3, :3], p) + T[:, :3, 3]


def _scanner_points_world(survey: SimulatedSurvey, T_base_scanner: np.ndarray) -> np.ndarray:
    xyz = np.concatenate([s.xyz for s in survey.scanner_slices])
    t = np.concatenate([s.time for s in survey.scanner_slices])
    T = survey.gt_trajectory.interpolate_matrices(t) @ T_base_scanner
    return np.einsum("nij,nj->ni", T[:, :3, :3], xyz) + T[:, :3, 3]


def test_same_seed_same_data_other_seed_differs() -> None:
    a = simulate_survey(preset_config("tiny", seed=3, duration=3.0))
    b = simulate_survey(preset_config("tiny", seed=3, duration=3.0))
    c = simulate_survey(preset_config("tiny", seed=4, duration=3.0))
    assert np.array_equal(a.gt_trajectory.translations, b.gt_trajectory.translations)
    for sa, sb in zip(a.scanner_slices, b.scanner_slices, strict=True):
        assert sa.stamp == sb.stamp
        assert sa.xyz.tobytes() == sb.xyz.tobytes()
        assert sa.intensity.tobytes() == sb.intensity.tobytes()
    for pa, pb in zip(a.profiler_scans, b.profiler_scans, strict=True):
        assert pa.ranges.tobytes() == pb.ranges.tobytes()
    assert a.guess_rig == b.guess_rig
    assert np.array_equal(a.gt_occupancy.data, b.gt_occupancy.data)
    assert a.guess_rig != c.guess_rig
    assert a.scanner_slices[10].xyz.tobytes() != c.scanner_slices[10].xyz.tobytes()


def test_counts_and_timing(tiny_survey: SimulatedSurvey) -> None:
    cfg = tiny_survey.config
    traj = tiny_survey.gt_trajectory
    assert np.median(np.diff(traj.times)) <= 1.0 / 200.0
    n_scans = len(tiny_survey.profiler_scans)
    assert abs(n_scans - cfg.duration * cfg.profiler_rate) <= 2
    assert abs(len(tiny_survey.scanner_slices) - cfg.duration * cfg.scanner_slice_rate) <= 2
    scan = tiny_survey.profiler_scans[0]
    assert len(scan.ranges) == 541
    assert scan.time_increment * 720 == pytest.approx(1.0 / cfg.profiler_rate)
    # every measurement lies inside the ground-truth trajectory, in time order
    last = tiny_survey.scanner_slices[-1]
    assert tiny_survey.profiler_scans[-1].beam_times[-1] <= traj.end
    assert last.time.max() <= traj.end and tiny_survey.scanner_slices[0].time.min() >= traj.start
    for s in tiny_survey.scanner_slices[:50]:
        assert np.all(np.diff(s.time) > 0) and s.time[0] >= s.stamp
    # imperfections: no-returns as inf (none indoors but dropouts NaN ≈ 1 %), missing points
    ranges = np.concatenate([s.ranges for s in tiny_survey.profiler_scans])
    assert 0.004 < np.isnan(ranges).mean() < 0.02
    points = sum(len(s) for s in tiny_survey.scanner_slices)
    assert 0.97 < points / (len(tiny_survey.scanner_slices) * cfg.scanner_beams) < 0.995


def test_gait_and_walk(tiny_dir: Path, tiny_survey: SimulatedSurvey) -> None:
    traj = read_tum(tiny_dir / "gt_trajectory.tum")
    cfg = tiny_survey.config
    t = traj.times - traj.times[0]
    walking = (t > cfg.stand_time + 1.5) & (t < cfg.duration - cfg.stand_time - 1.5)
    rate = 1.0 / np.median(np.diff(traj.times))
    xy = traj.translations[:, :2]
    speed = np.linalg.norm(np.gradient(xy, axis=0), axis=1) * rate
    assert 1.05 < np.median(speed[walking]) < 1.35
    # the walk ends where it started (a loop)
    assert np.linalg.norm(xy[-1] - xy[0]) < 0.3
    z = traj.translations[:, 2]
    assert 1.2 < np.mean(z) < 1.4
    window = int(rate)  # remove the slow part with a 1 s moving average
    kernel = np.ones(window) / window

    def band(signal: np.ndarray) -> np.ndarray:
        return (signal - np.convolve(signal, kernel, mode="same"))[walking]

    def dominant(signal: np.ndarray) -> float:
        spectrum = np.abs(np.fft.rfft(signal * np.hanning(len(signal))))
        freqs = np.fft.rfftfreq(len(signal), 1.0 / rate)
        return float(freqs[np.argmax(spectrum[1:]) + 1])

    bob = band(z)
    assert 0.015 < np.percentile(bob, 99) - np.percentile(bob, 1) < 0.045  # peak-to-peak 2-3 cm
    assert 1.6 < dominant(bob) < 2.3
    rpy = traj.rotations.as_euler("xyz", degrees=True)
    roll, pitch = band(rpy[:, 0]), band(rpy[:, 1])
    assert 0.7 < np.sqrt(2) * roll.std() < 2.5 and 0.7 < dominant(roll) < 1.2
    assert 0.5 < np.sqrt(2) * pitch.std() < 1.8
    # smooth yaw: no jumps, bounded rate
    yaw = np.unwrap(np.deg2rad(rpy[:, 2]))
    assert np.max(np.abs(np.diff(yaw))) * rate < 3.0


def test_scanner_points_lie_on_the_scene(
    tiny_survey: SimulatedSurvey, mesh_distance: Distance
) -> None:
    noise = tiny_survey.config.scanner_noise
    d = mesh_distance(
        _scanner_points_world(tiny_survey, tiny_survey.gt_rig.sensor("scanner").T_base_sensor)
    )
    assert np.median(d) < 1.5 * noise
    near = d[d < 6 * noise]  # people and outliers excluded
    assert np.sqrt(np.mean(near**2)) < 1.2 * noise
    assert (d > 0.05).mean() < 0.05
    # with the perturbed guess the cloud is visibly off
    guess = mesh_distance(
        _scanner_points_world(tiny_survey, tiny_survey.guess_rig.sensor("scanner").T_base_sensor)
    )
    assert np.median(guess) > 3 * np.median(d)


def test_profiler_beams_lie_on_the_scene(
    tiny_survey: SimulatedSurvey, mesh_distance: Distance
) -> None:
    noise = tiny_survey.config.profiler_noise
    d = mesh_distance(_profiler_points_world(tiny_survey))
    assert np.median(d) < 1.5 * noise
    assert (d > 0.1).mean() < 0.05


def test_tf_static_is_a_perturbed_guess(tiny_dir: Path, tiny_survey: SimulatedSurvey) -> None:
    from rosbags.highlevel import AnyReader

    truth = read_rig(tiny_dir / "gt_rig.yaml")
    assert truth == tiny_survey.gt_rig
    with AnyReader([tiny_dir / "survey.bag"]) as reader:
        conns = [c for c in reader.connections if c.topic == "/tf_static"]
        transforms = [
            t
            for _, _, raw in reader.messages(connections=conns)
            for t in reader.deserialize(raw, conns[0].msgtype).transforms
        ]
    by_child = {t.child_frame_id: t for t in transforms}
    assert set(by_child) == {"profiler", "scanner"}
    for role, max_deg, max_m in (("scanner", 3.0, 0.05), ("profiler", 0.0, 0.0)):
        msg = by_child[role].transform
        T_true = truth.sensor(role).T_base_sensor
        q = [msg.rotation.x, msg.rotation.y, msg.rotation.z, msg.rotation.w]
        angle = np.degrees(
            (Rotation.from_quat(q) * Rotation.from_matrix(T_true[:3, :3]).inv()).magnitude()
        )
        shift = np.linalg.norm(
            [
                msg.translation.x - T_true[0, 3],
                msg.translation.y - T_true[1, 3],
                msg.translation.z - T_true[2, 3],
            ]
        )
        assert angle <= max_deg + 1e-6 and shift <= max_m + 1e-9
        if role == "scanner":
            assert angle > 0.5 or shift > 0.01  # really perturbed


def test_logs_read_back_with_rosbags_and_mcap(tiny_dir: Path, tiny_survey: SimulatedSurvey) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    expected = {
        "/tf_static": 1,
        "/profiler/scan": len(tiny_survey.profiler_scans),
        "/scanner/points": len(tiny_survey.scanner_slices),
    }
    for log in (tiny_dir / "survey.bag", tiny_dir / "survey"):
        with AnyReader([log]) as reader:
            counts = {c.topic: c.msgcount for c in reader.connections}
            assert counts == expected
            conn = next(c for c in reader.connections if c.topic == "/scanner/points")
            _, _, raw = next(reader.messages(connections=[conn]))
            cloud = reader.deserialize(raw, conn.msgtype)
            assert cloud.header.frame_id == "scanner"
            assert [f.name for f in cloud.fields] == ["x", "y", "z", "intensity", "time"]
            table = np.frombuffer(cloud.data, dtype="<f4").reshape(-1, 5)
            first = tiny_survey.scanner_slices[0]
            np.testing.assert_allclose(table[:, :3], first.xyz, atol=1e-5)
            header_t = cloud.header.stamp.sec + 1e-9 * cloud.header.stamp.nanosec
            np.testing.assert_allclose(table[:, 4] + header_t, first.time, atol=1e-6)
    with (tiny_dir / "survey.mcap").open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        counts: dict[str, int] = {}
        for _, channel, _, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/profiler/scan" and counts[channel.topic] == 1:
                assert len(decoded.ranges) == 541 and decoded.header.frame_id == "profiler"
    assert counts == expected


def test_ground_truth_files(tiny_dir: Path, tiny_survey: SimulatedSurvey) -> None:
    import json

    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(str(tiny_dir / "gt_scene.ply"))
    vertices, triangles = tiny_survey.scene.mesh()
    assert len(mesh.triangles) == len(triangles)
    np.testing.assert_allclose(np.asarray(mesh.vertices), vertices, atol=1e-4)
    info = json.loads((tiny_dir / "survey.json").read_text())
    assert info["seed"] == 7 and info["counts"]["scanner_slices"] == len(tiny_survey.scanner_slices)
    assert not any(p.name.startswith(".") for p in tiny_dir.iterdir())  # no temporary leftovers


def test_ground_truth_occupancy(tiny_survey: SimulatedSurvey, mesh_distance: Distance) -> None:
    grid = tiny_survey.gt_occupancy
    assert grid.resolution == 0.05
    centres = grid.cell_centres()
    z = tiny_survey.config.base_height + 0.08
    occupied = centres[grid.occupied]
    d = mesh_distance(np.column_stack([occupied, np.full(len(occupied), z)]))
    assert np.median(d) < 0.03 and np.mean(d < 0.1) > 0.95  # walls, pillars, tall furniture
    # the start pose stands in free space, well inside a known region
    row, col = grid.world_to_cell(np.zeros((1, 2)))[0]
    assert grid.data[row - 5 : row + 6, col - 5 : col + 6].max() == 0
    assert grid.free.sum() > 20 * grid.occupied.sum()


def test_actuated_variant() -> None:
    survey = simulate_survey(preset_config("tiny", variant="actuated", duration=3.0, people=0))
    assert survey.scanner_slices == [] and survey.actuated_scans
    assert set(survey.gt_rig.sensors) == {"profiler", "actuated"}
    joints = survey.joint_states
    assert 95 < len(joints) / 3.0 < 101 and joints[0].names == ("tilt_joint",)
    scan = survey.actuated_scans[0]
    assert scan.frame_id == "tilt_laser"
    mount = survey.gt_rig.sensor("actuated")
    assert mount.actuation is not None
    assert mount.actuation.joint == "tilt_joint" and mount.actuation.joint_axis == (1.0, 0.0, 0.0)
    # reconstruct: base <- tilt_base <- Rx(theta(t)) <- laser, theta interpolated from JointStates
    jt = np.array([j.stamp for j in joints])
    theta = np.unwrap(np.array([j.positions[0] for j in joints]))
    points, times = [], []
    for s in survey.actuated_scans[::4]:
        ok = s.valid
        a, r = s.angles[ok], s.ranges[ok].astype(np.float64)
        t = s.beam_times[ok]
        laser = np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros(len(r))])
        th = np.interp(t, jt, theta)
        points.append(Rotation.from_rotvec(th[:, None] * [1.0, 0.0, 0.0]).apply(laser))
        times.append(t)
    p, t = np.concatenate(points), np.concatenate(times)
    T = survey.gt_trajectory.interpolate_matrices(t) @ mount.T_base_sensor
    world = np.einsum("nij,nj->ni", T[:, :3, :3], p) + T[:, :3, 3]
    import open3d as o3d

    v, f = survey.scene.mesh()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
    d = scene.compute_distance(o3d.core.Tensor(world.astype(np.float32))).numpy()
    assert np.median(d) < 1.5 * survey.config.actuated_noise


def test_actuated_log_has_joint_states_and_tf(tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    survey = simulate_survey(preset_config("tiny", variant="actuated", duration=2.0, people=0))
    log = write_survey(survey, tmp_path, "ros2", storage="sqlite3")
    with AnyReader([log]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts["/tilt/scan"] == len(survey.actuated_scans)
    assert counts["/joint_states"] == counts["/tf"] == len(survey.joint_states)


@pytest.mark.parametrize("fmt", ["bag", "ros2", "mcap"])
def test_wheel_odometry_drifts_like_a_robot_and_reads_back(tmp_path: Path, fmt: str) -> None:
    from lasermap_cli.io.logs import open_log

    config = preset_config("tiny", duration=6.0, people=0, odometry_rate=50.0)
    survey = simulate_survey(config)
    base = simulate_survey(preset_config("tiny", duration=6.0, people=0))
    # the odometry stream has its own random stream: the other data are unchanged
    assert np.array_equal(
        survey.profiler_scans[10].ranges, base.profiler_scans[10].ranges, equal_nan=True
    )
    odo = survey.odometry
    assert len(odo) == 300 and odo[0].frame_id == "odom" and odo[0].child_frame == "base_link"
    xy = np.array([o.translation[:2] for o in odo])
    gt = survey.gt_trajectory.interpolate_matrices(np.array([o.stamp for o in odo]))[:, :2, 3]
    length = np.hypot(*np.diff(xy, axis=0).T).sum()
    gt_length = np.hypot(*np.diff(gt, axis=0).T).sum()
    # 2 % scale error plus slip noise; it starts at the first pose and drifts from there
    assert 1.005 < length / gt_length < 1.04
    assert np.allclose(xy[0], gt[0]) and 0.01 < np.hypot(*(xy[-1] - gt[-1])) < 1.0
    log = write_survey(survey, tmp_path, fmt)
    with open_log(log) as opened:
        back = list(opened.odometry("/odom"))
    assert len(back) == len(odo)
    assert np.allclose(back[-1].translation, odo[-1].translation)
    assert np.allclose(back[-1].rotation_xyzw, odo[-1].rotation_xyzw)


def test_bad_options_are_one_line_errors(tiny_survey: SimulatedSurvey, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="unknown simulation preset 'huge'"):
        preset_config("huge")
    with pytest.raises(ConfigError, match="'people'"):
        preset_config("tiny", people=-1)
    with pytest.raises(ExportError, match="unknown log format 'zip'"):
        write_survey(tiny_survey, tmp_path, "zip")
    with pytest.raises(
        ExportError, match=r"a ROS1 bag takes compression none, lz4 or bz2, not 'zstd'"
    ):
        write_survey(tiny_survey, tmp_path, "bag", compression="zstd")
    assert not (tmp_path / "survey.bag").exists()


def test_people_step_aside_instead_of_walking_through_the_surveyor() -> None:
    """A person whose loop passes right through the (standing) carrier keeps the clearance
    and is back on the loop once past."""
    from lasermap_cli.simulate.motion import PeopleModel, smooth_route

    loop = smooth_route([(-5.0, 0.0), (5.0, 0.0), (5.0, 4.0), (-5.0, 4.0)])
    lower = loop.xy[loop.xy[:, 1] < 2.0]
    carrier_xy = lower[np.argmin(np.abs(lower[:, 0]))]  # on the loop's lower straight
    free = PeopleModel((loop,), np.zeros(1), np.array([1.2]), 0.0)
    polite = PeopleModel(
        (loop,),
        np.zeros(1),
        np.array([1.2]),
        0.0,
        carrier=lambda t: np.repeat(carrier_xy[None], len(t), axis=0),
        clearance=0.6,
    )
    times = np.linspace(0.0, loop.length / 1.2, 2000)
    a, b = free.centres(times)[:, 0], polite.centres(times)[:, 0]
    assert np.hypot(*(a - carrier_xy).T).min() < 0.05  # the loop goes through the carrier
    gap = np.hypot(*(b - carrier_xy).T)
    assert gap.min() >= 0.6 - 1e-9
    away = np.hypot(*(a - carrier_xy).T) > 0.6
    np.testing.assert_allclose(b[away], a[away])
    assert np.max(np.hypot(*np.diff(b, axis=0).T)) < 0.7  # no teleport: at most the clearance
