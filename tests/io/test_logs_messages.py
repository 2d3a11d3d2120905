"""Decoders (io/messages.py) and the tf buffer (io/tf.py) on message objects built in memory."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lasermap_cli.errors import LogError
from lasermap_cli.io.messages import (
    PointTimeFormat,
    decode_imu,
    decode_joint_state,
    decode_laserscan,
    decode_odometry,
    decode_pointcloud2,
    decode_pointcloud2_batch,
    decode_tf,
    detect_point_time_format,
)
from lasermap_cli.io.records import TransformSample
from lasermap_cli.io.tf import TransformBuffer
from tests.io.logs_factory import (
    TS1,
    TS2,
    imu,
    joint_state,
    laserscan,
    odometry,
    pointcloud,
    tf_message,
)

STAMP = 1_700_000_123.25  # large epoch stamp: float32 + stamp would lose precision
N = 257


def _xyz(n: int = N) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    return {
        "x": rng.uniform(-20, 20, n).astype(np.float32),
        "y": rng.uniform(-20, 20, n).astype(np.float32),
        "z": rng.uniform(-2, 5, n).astype(np.float32),
    }


REL = np.linspace(0.0, 0.0099, N)  # seconds after the stamp

# (field name, raw values, expected absolute times, expected description)
TIME_CASES: dict[str, tuple[str, np.ndarray, np.ndarray, str]] = {
    "ouster_t_u32_ns": (
        "t",
        (REL * 1e9).round().astype(np.uint32),
        STAMP + (REL * 1e9).round() * 1e-9,
        "relative ns",
    ),
    "velodyne_time_f32_s": (
        "time",
        REL.astype(np.float32),
        STAMP + REL.astype(np.float32).astype(np.float64),
        "relative s",
    ),
    "velodyne_time_f32_s_negative": (
        "time",
        (REL - 0.01).astype(np.float32),
        STAMP + (REL - 0.01).astype(np.float32).astype(np.float64),
        "relative s",
    ),
    "hesai_timestamp_f64_abs_s": ("timestamp", STAMP + REL, STAMP + REL, "absolute s"),
    "timestamp_f64_abs_ns": ("timestamp", (STAMP + REL) * 1e9, STAMP + REL, "absolute ns"),
    "livox_offset_time_u32_ns": (
        "offset_time",
        (REL * 1e9).round().astype(np.uint32),
        STAMP + (REL * 1e9).round() * 1e-9,
        "relative ns",
    ),
    "time_stamp_f64_abs_s": ("time_stamp", STAMP + REL, STAMP + REL, "absolute s"),
    "time_offset_f32_ns": (
        "time_offset",
        (REL * 1e9).astype(np.float32),
        STAMP + (REL * 1e9).astype(np.float32).astype(np.float64) * 1e-9,
        "relative ns",
    ),
}


def _stamp(msg: Any) -> float:
    return float(msg.header.stamp.sec) + 1e-9 * float(msg.header.stamp.nanosec)


@pytest.mark.parametrize("bigendian", [False, True], ids=["le", "be"])
@pytest.mark.parametrize("padding", [0, 3], ids=["packed", "padded"])
@pytest.mark.parametrize("case", sorted(TIME_CASES))
def test_pointcloud2_layouts_and_time_fields(case: str, padding: int, bigendian: bool) -> None:
    name, raw, expected, description = TIME_CASES[case]
    cols = {
        **_xyz(),
        "intensity": np.arange(N, dtype=np.uint16),
        name: raw,
        "ring": (np.arange(N) % 16).astype(np.uint8),
    }
    msg = pointcloud(STAMP, cols, bigendian=bigendian, padding=padding)(TS2)
    out = decode_pointcloud2(msg)
    stamp = _stamp(msg)
    np.testing.assert_array_equal(
        out.xyz, np.column_stack([cols["x"], cols["y"], cols["z"]]).astype(np.float64)
    )
    np.testing.assert_array_equal(out.intensity, cols["intensity"].astype(np.float32))
    np.testing.assert_array_equal(out.ring, cols["ring"].astype(np.int32))
    assert out.time.dtype == np.float64
    # absolute times to a microsecond: no float32 precision loss at epoch magnitudes
    np.testing.assert_allclose(out.time - stamp, expected - stamp, atol=1e-6, rtol=0)
    fmt = detect_point_time_format(raw, stamp, name)
    assert fmt.description == description
    # the batch decoder gives the same points
    batch = decode_pointcloud2_batch([msg, msg], 7)
    np.testing.assert_array_equal(batch.xyz[:N], out.xyz)
    np.testing.assert_allclose(batch.time[N:], out.time, atol=1e-9, rtol=0)
    np.testing.assert_array_equal(batch.slice_index, np.repeat([7, 8], N))


@pytest.mark.parametrize("kind", ["i1", "u1", "i2", "u2", "i4", "u4", "f4", "f8"])
def test_pointcloud2_every_datatype(kind: str) -> None:
    values = (np.arange(N) % 100).astype(kind)
    cols = {"x": values, "y": values, "z": values, "intensity": values}
    out = decode_pointcloud2(pointcloud(STAMP, cols, bigendian=kind == "i4")(TS1))
    np.testing.assert_array_equal(out.xyz[:, 2], values.astype(np.float64))
    np.testing.assert_array_equal(out.intensity, values.astype(np.float32))
    np.testing.assert_array_equal(out.time, np.full(N, _stamp(pointcloud(STAMP, cols)(TS1))))
    np.testing.assert_array_equal(out.ring, np.arange(N))


def test_pointcloud2_drops_nonfinite_points_and_handles_rows() -> None:
    cols = {**_xyz(), "time": REL.astype(np.float32)}
    cols["x"][[3, 10]] = np.nan
    cols["z"][20] = np.inf
    msg = pointcloud(STAMP, cols, height=1)(TS2)
    out = decode_pointcloud2(msg)
    assert len(out) == N - 3
    assert np.isfinite(out.xyz).all()
    # an organised cloud with row padding (row_step > width · point_step)
    cols4 = {k: v[:256] for k, v in _xyz().items()}
    msg4 = pointcloud(STAMP, cols4, height=4)(TS2)
    step = msg4.point_step
    rows = msg4.data.reshape(4, 64 * step)
    padded = np.concatenate([rows, np.full((4, 5), 0xAB, np.uint8)], axis=1).reshape(-1)
    msg4p = TS2.types["sensor_msgs/msg/PointCloud2"](
        header=msg4.header,
        height=4,
        width=64,
        fields=msg4.fields,
        is_bigendian=False,
        point_step=step,
        row_step=64 * step + 5,
        data=padded,
        is_dense=True,
    )
    np.testing.assert_array_equal(decode_pointcloud2(msg4p).xyz, decode_pointcloud2(msg4).xyz)


def test_pointcloud2_count_gt_one_field_and_missing_xyz() -> None:
    PF = TS2.types["sensor_msgs/msg/PointField"]
    base = pointcloud(STAMP, _xyz(4))(TS2)
    arr = np.zeros((4, 6), np.float32)
    arr[:, :3] = np.column_stack([_xyz(4)[a] for a in "xyz"])
    arr[:, 3:] = 7.0
    fields = [*base.fields[:3], PF(name="intensity", offset=12, datatype=7, count=3)]
    msg = TS2.types["sensor_msgs/msg/PointCloud2"](
        header=base.header,
        height=1,
        width=4,
        fields=fields,
        is_bigendian=False,
        point_step=24,
        row_step=96,
        data=np.frombuffer(arr.tobytes(), np.uint8),
        is_dense=True,
    )
    out = decode_pointcloud2(msg)
    np.testing.assert_array_equal(out.intensity, np.full(4, 7.0, np.float32))
    bad = pointcloud(STAMP, {"x": np.zeros(3, np.float32), "y": np.zeros(3, np.float32)})(TS2)
    with pytest.raises(LogError, match=r"PointCloud2 without z field\(s\) \(fields: x, y\)"):
        decode_pointcloud2(bad)


def test_time_format_rule_edge_cases() -> None:
    # one point: integers are ns, small floats are seconds
    assert detect_point_time_format(np.array([5000], np.uint32), 10.0, "t") == PointTimeFormat(
        "t", True, 1e-9
    )
    assert detect_point_time_format(np.array([0.004], np.float32), 10.0, "time") == PointTimeFormat(
        "time", True, 1.0
    )
    # a log whose clock starts at zero: relative offsets stay relative, absolute times stay absolute
    assert detect_point_time_format(np.linspace(0, 0.05, 9), 0.01, "time").relative
    assert not detect_point_time_format(np.linspace(12.0, 12.1, 9), 12.0, "timestamp").relative
    # a fixed format from the log overrides per-message detection
    cols = {**_xyz(2), "t": np.array([0, 1], np.uint32)}
    out = decode_pointcloud2(
        pointcloud(STAMP, cols)(TS2), time_format=PointTimeFormat("t", True, 1e-3)
    )
    assert out.time[1] - out.time[0] == pytest.approx(1e-3, abs=1e-6)


def test_simple_decoders() -> None:
    ranges = np.array([1.0, np.inf, np.nan, 40.0, 2.5], np.float32)
    for ts in (TS1, TS2):
        scan = decode_laserscan(laserscan(STAMP, ranges, frame="/profiler")(ts))
        assert scan.frame_id == "profiler"
        assert scan.stamp == pytest.approx(STAMP, abs=1e-6)
        np.testing.assert_array_equal(scan.ranges, ranges)
        assert scan.valid.tolist() == [True, False, False, False, True]
        js = decode_joint_state(joint_state(STAMP, ["tilt_joint"], [0.3])(ts))
        assert js.names == ("tilt_joint",) and js.positions.tolist() == [0.3]
        im = decode_imu(imu(STAMP)(ts))
        assert im.linear_acceleration.tolist() == [0.0, 0.0, 9.81]
        od = decode_odometry(odometry(STAMP, 2.0)(ts))
        assert od.translation.tolist() == [2.0, 0.0, 0.0] and od.covariance[1, 0] == 6.0
        tfs = decode_tf(
            tf_message(STAMP, [("/base_link", "laser", (1, 2, 3), (0, 0, 0, 1))])(ts), static=True
        )
        assert tfs[0].parent == "base_link" and tfs[0].child == "laser" and tfs[0].static


def test_a_clockwise_scan_is_turned_around() -> None:
    """A negative angle increment: the same beams (direction, time, range, intensity), in the
    order of increasing angle."""
    ranges = np.array([1.0, 2.0, np.inf, 4.0, 5.0], np.float32)
    for ts in (TS1, TS2):
        msg = laserscan(STAMP, ranges, angle_min=0.5, angle_increment=-0.1, time_increment=1e-3)
        scan = decode_laserscan(msg(ts))
        assert scan.angle_increment == pytest.approx(0.1)
        assert scan.time_increment == pytest.approx(-1e-3)
        np.testing.assert_array_equal(scan.ranges, ranges[::-1])
        np.testing.assert_array_equal(scan.intensities, np.arange(5, dtype=np.float32)[::-1])
        np.testing.assert_allclose(scan.angles, (0.5 - 0.1 * np.arange(5))[::-1])
        np.testing.assert_allclose(scan.beam_times, (STAMP + 1e-3 * np.arange(5))[::-1])


# --------------------------------------------------------------------------- TransformBuffer


def _sample(
    parent: str, child: str, t: float, xyz: Any, rot: Rotation, static: bool
) -> TransformSample:
    return TransformSample(t, parent, child, np.asarray(xyz, float), rot.as_quat(), static)


def test_transform_buffer_chains_and_interpolation() -> None:
    r = Rotation.from_euler("z", 90, degrees=True)
    buf = TransformBuffer(
        [
            _sample("base_link", "profiler", 0, [0.2, 0, 0.5], Rotation.identity(), True),
            _sample("base_link", "scanner_mount", 0, [0, 0, 1.0], r, True),
            _sample("scanner_mount", "scanner", 0, [0.1, 0, 0], Rotation.identity(), True),
            _sample("odom", "base_link", 10.0, [0, 0, 0], Rotation.identity(), False),
            _sample(
                "odom",
                "base_link",
                12.0,
                [2, 0, 0],
                Rotation.from_euler("z", 40, degrees=True),
                False,
            ),
        ]
    )
    T_base_scanner = buf.lookup("base_link", "scanner")
    np.testing.assert_allclose(T_base_scanner[:3, 3], [0, 0.1, 1.0], atol=1e-12)
    T_profiler_scanner = buf.lookup("profiler", "scanner")
    np.testing.assert_allclose(T_profiler_scanner[:3, 3], [-0.2, 0.1, 0.5], atol=1e-12)
    np.testing.assert_allclose(
        buf.lookup("scanner", "profiler") @ T_profiler_scanner, np.eye(4), atol=1e-12
    )
    T = buf.lookup("odom", "base_link", 11.0)
    np.testing.assert_allclose(T[:3, 3], [1, 0, 0], atol=1e-12)
    assert Rotation.from_matrix(T[:3, :3]).as_euler("xyz", degrees=True)[2] == pytest.approx(20.0)
    many = buf.lookup_many("odom", "scanner", [10.0, 11.0, 12.0])
    assert many.shape == (3, 4, 4)
    np.testing.assert_allclose(many[1], T @ T_base_scanner, atol=1e-12)
    assert buf.is_static_frame("scanner", "base_link")
    assert not buf.is_static_frame("scanner") and not buf.is_static_frame("base_link")
    assert not buf.is_static_frame("base_link", "scanner")  # not above it: no static chain
    assert [s.child for s in buf.static_transforms()] == ["profiler", "scanner_mount", "scanner"]
    with pytest.raises(LogError, match=r"unknown frame 'camera' \(known frames: base_link, odom"):
        buf.lookup("camera", "base_link")
    with pytest.raises(
        LogError,
        match=r"no transform 'odom' → 'base_link' at 13\.000000 s \(samples span \[10\.000000, 12\.000000\] s\)",
    ):
        buf.lookup("odom", "profiler", 13.0)
    with pytest.raises(LogError, match="is dynamic; a lookup time is needed"):
        buf.lookup("odom", "profiler")
    buf.add(_sample("map", "other", 0, [0, 0, 0], Rotation.identity(), True))
    with pytest.raises(LogError, match="are not connected"):
        buf.lookup("other", "scanner")
