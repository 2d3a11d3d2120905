"""open_log over every format: round trips of what rosbags'/mcap's writers wrote, errors, detection."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lasermap_cli.errors import LogError
from lasermap_cli.io.logs import Log, detect_topics, normalize_msgtype, open_log
from tests.io.logs_factory import (
    FORMATS,
    Entry,
    imu,
    joint_state,
    laserscan,
    odometry,
    pointcloud,
    tf_message,
    write_log,
)

T0 = 1_700_000_000.0
N_SCANS = 12
N_SLICES = 30


def _scan_ranges(i: int) -> np.ndarray:
    r = np.linspace(0.5, 20.0, 181, dtype=np.float32) + i
    r[5] = np.inf
    r[6] = np.nan
    return r


def _slice_columns(i: int) -> dict[str, np.ndarray]:
    n = 40 + i  # slices of different sizes
    rng = np.random.default_rng(i)
    cols = {
        "x": rng.uniform(-10, 10, n).astype(np.float32),
        "y": rng.uniform(-10, 10, n).astype(np.float32),
        "z": rng.uniform(-1, 3, n).astype(np.float32),
        "intensity": rng.uniform(0, 255, n).astype(np.float32),
        "time": np.linspace(0.0, 0.004, n).astype(np.float32),
    }
    cols["x"][0] = np.nan  # dropped by the decoder
    return cols


def _entries() -> list[Entry]:
    out = [
        Entry(
            "/tf_static",
            "tf2_msgs/msg/TFMessage",
            round(T0 * 1e9),
            tf_message(
                T0,
                [
                    ("base_link", "profiler", (0.1, 0.0, 0.4), (0.0, 0.0, 0.0, 1.0)),
                    (
                        "base_link",
                        "scanner",
                        (0.0, 0.0, 0.8),
                        tuple(Rotation.from_euler("y", 30, degrees=True).as_quat()),
                    ),
                ],
            ),
        )
    ]
    for i in range(N_SCANS):
        s = T0 + 0.025 * i
        out.append(
            Entry(
                "/profiler/scan",
                "sensor_msgs/msg/LaserScan",
                round(s * 1e9) + 1500,
                laserscan(s, _scan_ranges(i)),
            )
        )
        out.append(Entry("/imu", "sensor_msgs/msg/Imu", round(s * 1e9) + 100, imu(s)))
    for i in range(N_SLICES):
        s = T0 + 0.01 * i
        out.append(
            Entry(
                "/scanner/points",
                "sensor_msgs/msg/PointCloud2",
                round(s * 1e9) + 2500,
                pointcloud(s, _slice_columns(i)),
            )
        )
    for i in range(5):
        s = T0 + 0.1 * i
        q = tuple(Rotation.from_euler("z", 10 * i, degrees=True).as_quat())
        out.append(
            Entry(
                "/tf",
                "tf2_msgs/msg/TFMessage",
                round(s * 1e9),
                tf_message(s, [("odom", "base_link", (float(i), 0.0, 0.0), q)]),
            )
        )
        out.append(
            Entry(
                "/joint_states",
                "sensor_msgs/msg/JointState",
                round(s * 1e9),
                joint_state(s, ["tilt_joint"], [0.1 * i]),
            )
        )
        out.append(Entry("/odom", "nav_msgs/msg/Odometry", round(s * 1e9), odometry(s, float(i))))
    return out


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("logs")
    entries = _entries()
    return {fmt: write_log(folder / fmt, fmt, entries) for fmt in FORMATS}


@pytest.mark.parametrize("fmt", FORMATS)
def test_round_trip(logs: dict[str, Path], fmt: str) -> None:
    with open_log(logs[fmt]) as log:
        assert isinstance(log, Log)
        expected_format = {"bag": "ros1-bag", "bag-bz2": "ros1-bag", "bag-lz4": "ros1-bag"}.get(
            fmt, fmt
        )
        assert log.format == expected_format
        topics = log.topics()
        assert {n: (t.msgtype, t.count) for n, t in topics.items()} == {
            "/imu": ("sensor_msgs/msg/Imu", N_SCANS),
            "/joint_states": ("sensor_msgs/msg/JointState", 5),
            "/odom": ("nav_msgs/msg/Odometry", 5),
            "/profiler/scan": ("sensor_msgs/msg/LaserScan", N_SCANS),
            "/scanner/points": ("sensor_msgs/msg/PointCloud2", N_SLICES),
            "/tf": ("tf2_msgs/msg/TFMessage", 5),
            "/tf_static": ("tf2_msgs/msg/TFMessage", 1),
        }
        scan_topic = topics["/profiler/scan"]
        assert scan_topic.first == pytest.approx(T0 + 1.5e-6, abs=1e-6)
        assert scan_topic.last == pytest.approx(T0 + 0.025 * (N_SCANS - 1) + 1.5e-6, abs=1e-6)
        assert scan_topic.rate_hz == pytest.approx(40.0, rel=1e-4)
        assert log.start == pytest.approx(T0, abs=1e-6)
        assert log.end == pytest.approx(T0 + 0.4, abs=1e-6)

        scans = list(log.scans("/profiler/scan"))
        assert len(scans) == N_SCANS
        for i, scan in enumerate(scans):
            assert scan.stamp == pytest.approx(T0 + 0.025 * i, abs=1e-6)
            assert scan.frame_id == "profiler"
            np.testing.assert_array_equal(scan.ranges, _scan_ranges(i))

        slices = list(log.slices("/scanner/points"))
        assert len(slices) == N_SLICES
        for i, sl in enumerate(slices):
            cols = _slice_columns(i)
            keep = np.isfinite(cols["x"])
            np.testing.assert_array_equal(
                sl.xyz, np.column_stack([cols[a][keep] for a in "xyz"]).astype(np.float64)
            )
            np.testing.assert_array_equal(sl.intensity, cols["intensity"][keep])
            np.testing.assert_array_equal(sl.time, sl.stamp + cols["time"][keep].astype(np.float64))
            assert sl.stamp == pytest.approx(T0 + 0.01 * i, abs=1e-6)
        assert log.point_time_format("/scanner/points").description == "relative s"

        batches = list(log.slice_batches("/scanner/points", max_points=200))
        assert all(len(b) <= 200 for b in batches)
        assert sum(len(b) for b in batches) == sum(len(s) for s in slices)
        xyz = np.concatenate([b.xyz for b in batches])
        np.testing.assert_array_equal(xyz, np.concatenate([s.xyz for s in slices]))
        np.testing.assert_array_equal(
            np.concatenate([b.time for b in batches]), np.concatenate([s.time for s in slices])
        )
        index = np.concatenate([b.slice_index for b in batches])
        np.testing.assert_array_equal(
            index, np.repeat(np.arange(N_SLICES), [len(s) for s in slices])
        )

        joints = list(log.joint_states("/joint_states"))
        assert [j.positions[0] for j in joints] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4])
        assert [o.translation[0] for o in log.odometry("/odom")] == [0.0, 1.0, 2.0, 3.0, 4.0]
        assert len(list(log.imu("/imu"))) == N_SCANS

        tf = log.tf()
        np.testing.assert_allclose(
            tf.lookup("profiler", "scanner")[:3, 3], [-0.1, 0.0, 0.4], atol=1e-12
        )
        T = tf.lookup("odom", "base_link", T0 + 0.25)
        np.testing.assert_allclose(T[:3, 3], [2.5, 0.0, 0.0], atol=1e-9)
        assert Rotation.from_matrix(T[:3, :3]).as_euler("xyz", degrees=True)[2] == pytest.approx(
            25.0
        )

        window = list(log.messages(["/imu", "/profiler/scan"], start=T0 + 0.05, end=T0 + 0.1))
        assert [m[0] for m in window] == ["/imu", "/profiler/scan", "/imu", "/profiler/scan"]
        assert all(T0 + 0.05 <= m[1] < T0 + 0.1 for m in window)

        found = detect_topics(log)
        assert (found.profiler, found.scanner, found.scanner_kind) == (
            "/profiler/scan",
            "/scanner/points",
            "pointcloud2",
        )


def test_normalize_msgtype() -> None:
    assert normalize_msgtype("sensor_msgs/LaserScan") == "sensor_msgs/msg/LaserScan"
    assert normalize_msgtype("sensor_msgs/msg/LaserScan") == "sensor_msgs/msg/LaserScan"


def test_topic_errors(logs: dict[str, Path]) -> None:
    with open_log(logs["mcap-ros2"]) as log:
        with pytest.raises(
            LogError,
            match=r"no topic '/velodyne_points' \(topics: /imu, /joint_states, /odom, /profiler/scan",
        ):
            next(log.slices("/velodyne_points"))
        with pytest.raises(
            LogError,
            match=r"topic '/imu' has type sensor_msgs/msg/Imu, expected sensor_msgs/msg/LaserScan",
        ):
            next(log.scans("/imu"))
        with pytest.raises(LogError, match="expected sensor_msgs/msg/PointCloud2"):
            list(log.slice_batches("/profiler/scan"))


def test_open_errors(tmp_path: Path, logs: dict[str, Path]) -> None:
    with pytest.raises(LogError, match=r"log not found: .*missing\.bag"):
        open_log(tmp_path / "missing.bag")
    (tmp_path / "plain").mkdir()
    (tmp_path / "plain" / "notes.txt").write_text("hello")
    with pytest.raises(LogError, match=r"is a directory but not a ROS 2 bag \(no metadata\.yaml\)"):
        open_log(tmp_path / "plain")
    (tmp_path / "x.bag").write_text("not a bag at all")
    with pytest.raises(LogError, match="is not a ROS 1 bag, a ROS 2 bag or an MCAP file"):
        open_log(tmp_path / "x.bag")


@pytest.mark.parametrize("fmt", ["bag-lz4", "ros2-sqlite3", "ros2-mcap", "mcap-ros2", "mcap-ros1"])
def test_truncated_logs(tmp_path: Path, logs: dict[str, Path], fmt: str) -> None:
    src = logs[fmt]
    dst = tmp_path / src.name
    if src.is_dir():
        shutil.copytree(src, dst)
        victim = next(p for p in dst.iterdir() if p.suffix in (".db3", ".mcap"))
    else:
        shutil.copy(src, dst)
        victim = dst
    data = victim.read_bytes()
    victim.write_bytes(data[: int(len(data) * 0.6)])
    with (
        pytest.raises(LogError, match=r"cannot read .*\(truncated or corrupt log\?\)"),
        open_log(dst) as log,
    ):
        for _ in log.messages():
            pass


def test_detect_topics_ambiguous(tmp_path: Path) -> None:
    cols = {
        "x": np.zeros(3, np.float32),
        "y": np.zeros(3, np.float32),
        "z": np.zeros(3, np.float32),
    }
    ranges = np.ones(10, np.float32)
    entries = [
        Entry(
            "/a/points",
            "sensor_msgs/msg/PointCloud2",
            round(T0 * 1e9),
            pointcloud(T0, cols, frame="a"),
        ),
        Entry(
            "/b/points",
            "sensor_msgs/msg/PointCloud2",
            round(T0 * 1e9),
            pointcloud(T0, cols, frame="b"),
        ),
        Entry(
            "/front/scan",
            "sensor_msgs/msg/LaserScan",
            round(T0 * 1e9),
            laserscan(T0, ranges, frame="front"),
        ),
        Entry(
            "/rear/scan",
            "sensor_msgs/msg/LaserScan",
            round(T0 * 1e9),
            laserscan(T0, ranges, frame="rear"),
        ),
    ]
    path = write_log(tmp_path / "amb", "mcap-ros2", entries)
    with open_log(path) as log:
        with pytest.raises(
            LogError,
            match=r"cannot tell the profiler topic among /front/scan \[frame front\], /rear/scan \[frame rear\]; pass --profiler-topic",
        ):
            detect_topics(log)
        with pytest.raises(
            LogError, match=r"cannot tell the scanner topic among /a/points \[frame a\], /b/points"
        ):
            detect_topics(log, profiler_topic="/front/scan")
        found = detect_topics(log, profiler_topic="/rear/scan", scanner_topic="/b/points")
        assert (found.profiler, found.scanner) == ("/rear/scan", "/b/points")
        with pytest.raises(
            LogError,
            match="has type sensor_msgs/msg/PointCloud2, expected sensor_msgs/msg/LaserScan",
        ):
            detect_topics(log, profiler_topic="/a/points")


def test_detect_topics_actuated(tmp_path: Path) -> None:
    ranges = np.ones(10, np.float32)
    entries = [
        Entry(
            "/tf_static",
            "tf2_msgs/msg/TFMessage",
            round(T0 * 1e9),
            tf_message(
                T0,
                [
                    ("base_link", "profiler", (0, 0, 0), (0, 0, 0, 1)),
                    ("base_link", "tilt_base", (0, 0, 0.3), (0, 0, 0, 1)),
                ],
            ),
        )
    ]
    for i in range(4):
        s = T0 + 0.05 * i
        q = tuple(Rotation.from_euler("x", 20 * i, degrees=True).as_quat())
        entries += [
            Entry(
                "/tf",
                "tf2_msgs/msg/TFMessage",
                round(s * 1e9),
                tf_message(s, [("tilt_base", "tilt_laser", (0, 0, 0), q)]),
            ),
            Entry(
                "/profiler/scan", "sensor_msgs/msg/LaserScan", round(s * 1e9), laserscan(s, ranges)
            ),
            Entry(
                "/tilt/scan",
                "sensor_msgs/msg/LaserScan",
                round(s * 1e9),
                laserscan(s, ranges, frame="tilt_laser"),
            ),
        ]
    with open_log(write_log(tmp_path / "act", "bag", entries)) as log:
        found = detect_topics(log)
        assert (found.profiler, found.scanner, found.scanner_kind) == (
            "/profiler/scan",
            "/tilt/scan",
            "laserscan",
        )
        assert found.frames == {"/profiler/scan": "profiler", "/tilt/scan": "tilt_laser"}
        T = log.tf().lookup("base_link", "tilt_laser", T0 + 0.075)
        roll = Rotation.from_matrix(T[:3, :3]).as_euler("xyz", degrees=True)[0]
        assert roll == pytest.approx(30.0, abs=1e-3)


def test_mcap_with_foreign_channel(tmp_path: Path) -> None:
    """A JSON channel beside ROS 2 ones is listed but skipped by messages(); asking for it fails."""
    from mcap.writer import Writer

    from tests.io.logs_factory import TS2

    path = tmp_path / "mixed.mcap"
    with open(path, "wb") as stream:
        w = Writer(stream)
        w.start(profile="", library="test")
        js = w.register_schema(name="Note", encoding="jsonschema", data=b"{}")
        jc = w.register_channel(topic="/notes", message_encoding="json", schema_id=js)
        text = TS2.generate_msgdef("sensor_msgs/msg/LaserScan", ros_version=2)[0]
        ls = w.register_schema(
            name="sensor_msgs/msg/LaserScan", encoding="ros2msg", data=text.encode()
        )
        lc = w.register_channel(topic="/scan", message_encoding="cdr", schema_id=ls)
        for i in range(3):
            t = round((T0 + 0.1 * i) * 1e9)
            msg = laserscan(T0 + 0.1 * i, np.ones(5, np.float32))(TS2)
            data = bytes(TS2.serialize_cdr(msg, "sensor_msgs/msg/LaserScan"))
            w.add_message(lc, log_time=t, data=data, publish_time=t)
            w.add_message(jc, log_time=t, data=b'{"a": 1}', publish_time=t)
        w.finish()
    with open_log(path) as log:
        assert log.topics()["/notes"].count == 3
        assert [m[0] for m in log.messages()] == ["/scan"] * 3
        assert len(list(log.scans("/scan"))) == 3
        with pytest.raises(LogError, match="uses message encoding 'json'"):
            next(log.messages("/notes"))
