"""Fuzzing the message path every log format shares: raw bytes → rosbags' deserialiser →
`Log` → the decoders of io/messages.py (and the tf buffer).

Property: any payload gives records or a `LogError` (one line), never another exception or a
warning. Payloads are random bytes, valid serialisations (CDR and ROS 1) with bytes flipped,
cut or inserted, and valid messages with hostile values (NaN, ±inf, extremes, random
PointCloud2 layouts). PointCloud2 layouts that are consistent are also checked against an
oracle: the decoded points are the ones the structured array holds.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from rosbags.typesys.store import Typestore

from lasermap_cli.errors import LogError
from lasermap_cli.io.logs import (
    IMU,
    JOINT_STATE,
    LASER_SCAN,
    ODOMETRY,
    POINT_CLOUD2,
    TF_MESSAGE,
    Log,
    _Backend,
    _Channel,
)
from lasermap_cli.io.messages import PointTimeFormat, decode_pointcloud2
from tests.fuzz._support import consume, fuzz_settings, result_or_domain_error
from tests.io.logs_factory import (
    TS1,
    TS2,
    imu,
    is_ros1,
    joint_state,
    laserscan,
    odometry,
    tf_message,
)

STAMP = 1_700_000_000.5


class _PayloadBackend(_Backend):
    """One topic whose messages are given payloads, deserialised as the bag and MCAP backends
    deserialise theirs (rosbags' typestore, CDR or ROS 1)."""

    kind = "fuzz"

    def __init__(self, topic: str, msgtype: str, payloads: Sequence[bytes], ros1: bool) -> None:
        super().__init__(Path("fuzz.mcap"))
        self.payloads = list(payloads)
        self.msgtype = msgtype
        self.store = TS1 if ros1 else TS2
        self.ros1 = ros1
        n = len(self.payloads)
        self.channels[topic] = _Channel(topic, msgtype, n, 0, max(n - 1, 0) * 1000)

    def raw(
        self, topics: Sequence[str], start_ns: int | None, stop_ns: int | None
    ) -> Iterator[Any]:
        for topic in topics:
            for i, payload in enumerate(self.payloads):
                yield topic, i * 1000, payload

    def deserializer(self, topic: str) -> Callable[[Any], Any]:
        store, msgtype = self.store, self.msgtype
        if self.ros1:
            return lambda raw: store.deserialize_ros1(raw, msgtype)
        return lambda raw: store.deserialize_cdr(raw, msgtype)

    def close(self) -> None:
        pass


def _log(topic: str, msgtype: str, payloads: Sequence[bytes], ros1: bool) -> Log:
    return Log(Path("fuzz.mcap"), _PayloadBackend(topic, msgtype, payloads, ros1))


def _read_all(log: Log, topic: str, msgtype: str) -> list[Any]:
    """Everything lasermap reads from a topic of ``msgtype`` (every reader of `Log`)."""
    if msgtype == LASER_SCAN:
        return [(scan, scan.points(), scan.beam_times) for scan in log.scans(topic)]
    if msgtype == POINT_CLOUD2:
        slices = consume(log.slices(topic))
        batches = consume(log.slice_batches(topic, max_points=64))
        return [slices, batches]
    if msgtype == JOINT_STATE:
        return consume(log.joint_states(topic))
    if msgtype == ODOMETRY:
        return consume(log.odometry(topic))
    if msgtype == IMU:
        return consume(log.imu(topic))
    if msgtype == TF_MESSAGE:
        samples = consume(log.transforms((topic,)))
        tf = log.tf()
        for parent, child in tf.dynamic_edges():
            tf.lookup(parent, child, tf.dynamic_edges()[(parent, child)][1])
        return samples
    raise AssertionError(msgtype)


def _serialize(msg: Any, msgtype: str, ros1: bool) -> bytes:
    store = TS1 if ros1 else TS2
    if ros1:
        return bytes(store.serialize_ros1(msg, msgtype))
    return bytes(store.serialize_cdr(msg, msgtype))


def _check(topic: str, msgtype: str, payloads: Sequence[bytes], ros1: bool) -> Any:
    return result_or_domain_error(
        lambda: _read_all(_log(topic, msgtype, payloads, ros1), topic, msgtype)
    )


# ---------------------------------------------------------------------------- valid seeds


def _pointcloud_seed(ts: Typestore) -> Any:
    return _cloud_message(
        ts,
        [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("intensity", 12, 7, 1), ("t", 16, 6, 1)],
        point_step=20,
        width=4,
        height=1,
        row_step=80,
        data=np.arange(80, dtype=np.uint8),
        bigendian=False,
    )


SEEDS: dict[str, Callable[[Typestore], Any]] = {
    LASER_SCAN: laserscan(STAMP, np.linspace(0.5, 5.0, 16, dtype=np.float32)),
    POINT_CLOUD2: _pointcloud_seed,
    JOINT_STATE: joint_state(STAMP, ["a", "b"], [0.1, 0.2]),
    ODOMETRY: odometry(STAMP, 1.0),
    IMU: imu(STAMP),
    TF_MESSAGE: tf_message(STAMP, [("base_link", "laser", (0.1, 0.0, 0.2), (0.0, 0.0, 0.0, 1.0))]),
}
TOPICS = {t: "/tf" if t == TF_MESSAGE else "/fuzz" for t in SEEDS}
MSGTYPES = sorted(SEEDS)


@functools.cache
def _seed_bytes(msgtype: str, ros1: bool) -> bytes:
    return _serialize(SEEDS[msgtype](TS1 if ros1 else TS2), msgtype, ros1)


@st.composite
def _mutated(draw: st.DrawFn, seed: bytes) -> bytes:
    """``seed`` with a few bytes flipped, a cut, an insertion or a length field made huge."""
    data = bytearray(seed)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["flip", "set", "cut", "insert", "u32"]))
        if not data:
            break
        i = draw(st.integers(0, len(data) - 1))
        if op == "flip":
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "set":
            data[i] = draw(st.sampled_from([0x00, 0x7F, 0x80, 0xFF]))
        elif op == "cut":
            del data[i:]
        elif op == "insert":
            data[i:i] = draw(st.binary(min_size=1, max_size=8))
        else:
            value = draw(st.sampled_from([0, 1, 0x7FFFFFFF, 0xFFFFFFFF, 0x10000]))
            data[i : i + 4] = value.to_bytes(4, "little")
    return bytes(data)


# ---------------------------------------------------------------------------- raw bytes


@fuzz_settings(1500)
@given(
    msgtype=st.sampled_from(MSGTYPES),
    ros1=st.booleans(),
    payload=st.binary(max_size=256),
)
def test_random_bytes_give_records_or_log_error(msgtype: str, ros1: bool, payload: bytes) -> None:
    out = _check(TOPICS[msgtype], msgtype, [payload], ros1)
    assert isinstance(out, (list, LogError))


@fuzz_settings(3000)
@given(data=st.data(), msgtype=st.sampled_from(MSGTYPES), ros1=st.booleans())
def test_mutated_messages_give_records_or_log_error(
    data: st.DataObject, msgtype: str, ros1: bool
) -> None:
    seed = _seed_bytes(msgtype, ros1)
    payload = data.draw(_mutated(seed))
    out = _check(TOPICS[msgtype], msgtype, [seed, payload], ros1)
    assert isinstance(out, (list, LogError))


# ---------------------------------------------------------------------------- hostile values

HOSTILE_FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, -1e300, 3.4e38, float("nan"), float("inf")]),
)
HOSTILE_F32 = st.one_of(
    st.floats(width=32, allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-38, -3.4e38, 3.4e38, float("nan"), float("inf")]),
)
UINT32 = st.one_of(st.integers(0, 2**32 - 1), st.sampled_from([0, 1, 2**31, 2**32 - 1]))
INT32 = st.integers(-(2**31), 2**31 - 1)
FRAMES = st.one_of(
    st.sampled_from(["", "/", "base_link", "/laser", "a/b", "laser"]), st.text(max_size=6)
)


def _header(ts: Typestore, sec: int, nanosec: int, frame: str) -> Any:
    """A header with any stamp the encoding can hold (ROS 1 times are unsigned)."""
    T = ts.types["builtin_interfaces/msg/Time"]
    H = ts.types["std_msgs/msg/Header"]
    if is_ros1(ts):
        return H(seq=0, stamp=T(sec=sec, nanosec=nanosec), frame_id=frame)
    return H(stamp=T(sec=sec, nanosec=nanosec), frame_id=frame)


@st.composite
def _stamps(draw: st.DrawFn) -> tuple[int, int]:
    return draw(INT32), draw(st.integers(0, 2**32 - 1))


@fuzz_settings(700)
@given(
    ros1=st.booleans(),
    stamp=_stamps(),
    frame=FRAMES,
    values=st.lists(HOSTILE_F32, min_size=6, max_size=6),
    ranges=st.lists(HOSTILE_F32, max_size=12),
    intensities=st.lists(HOSTILE_F32, max_size=12),
)
def test_laserscan_hostile_values(
    ros1: bool,
    stamp: tuple[int, int],
    frame: str,
    values: list[float],
    ranges: list[float],
    intensities: list[float],
) -> None:
    ts = TS1 if ros1 else TS2
    a_min, a_inc, t_inc, scan_time, r_min, r_max = values
    msg = ts.types[LASER_SCAN](
        header=_header(ts, *stamp, frame),
        angle_min=a_min,
        angle_max=a_min,
        angle_increment=a_inc,
        time_increment=t_inc,
        scan_time=scan_time,
        range_min=r_min,
        range_max=r_max,
        ranges=np.array(ranges, np.float32),
        intensities=np.array(intensities, np.float32),
    )
    out = _check("/fuzz", LASER_SCAN, [_serialize(msg, LASER_SCAN, ros1)], ros1)
    if isinstance(out, list):
        ((scan, _, _),) = out
        assert (
            scan.angle_increment >= 0
            or not np.isfinite(scan.angle_increment)
            or len(scan.ranges) < 2
        )
        assert len(scan.ranges) == len(ranges)


@fuzz_settings(500)
@given(
    ros1=st.booleans(),
    stamp=_stamps(),
    names=st.lists(st.text(max_size=5), max_size=4),
    position=st.lists(HOSTILE_FLOATS, max_size=5),
    velocity=st.lists(HOSTILE_FLOATS, max_size=5),
)
def test_joint_state_hostile_values(
    ros1: bool,
    stamp: tuple[int, int],
    names: list[str],
    position: list[float],
    velocity: list[float],
) -> None:
    ts = TS1 if ros1 else TS2
    msg = ts.types[JOINT_STATE](
        header=_header(ts, *stamp, ""),
        name=names,
        position=np.array(position, np.float64),
        velocity=np.array(velocity, np.float64),
        effort=np.zeros(0),
    )
    out = _check("/fuzz", JOINT_STATE, [_serialize(msg, JOINT_STATE, ros1)], ros1)
    if isinstance(out, list):
        (sample,) = out
        assert len(sample.positions) == len(sample.velocities) == len(names)


@st.composite
def _transform(draw: st.DrawFn, ts: Typestore) -> Any:
    V = ts.types["geometry_msgs/msg/Vector3"]
    Q = ts.types["geometry_msgs/msg/Quaternion"]
    Tr = ts.types["geometry_msgs/msg/Transform"]
    TS = ts.types["geometry_msgs/msg/TransformStamped"]
    nice = st.floats(-10, 10)
    v = draw(st.lists(st.one_of(nice, HOSTILE_FLOATS), min_size=7, max_size=7))
    if draw(st.booleans()):  # a valid rotation
        q = np.array(draw(st.lists(st.floats(-1, 1), min_size=4, max_size=4)))
        v[3:] = list(q)
    parent, child = (
        draw(st.sampled_from(["base_link", "odom", "laser", "/laser", ""])),
        draw(st.sampled_from(["base_link", "odom", "laser", "map", ""])),
    )
    return TS(
        header=_header(ts, *draw(_stamps()), parent),
        child_frame_id=child,
        transform=Tr(
            translation=V(x=v[0], y=v[1], z=v[2]), rotation=Q(x=v[3], y=v[4], z=v[5], w=v[6])
        ),
    )


@fuzz_settings(400)
@given(data=st.data(), ros1=st.booleans(), static=st.booleans(), messages=st.integers(1, 3))
def test_tf_hostile_values(data: st.DataObject, ros1: bool, static: bool, messages: int) -> None:
    ts = TS1 if ros1 else TS2
    payloads = [
        _serialize(
            ts.types[TF_MESSAGE](transforms=data.draw(st.lists(_transform(ts), max_size=3))),
            TF_MESSAGE,
            ros1,
        )
        for _ in range(messages)
    ]
    topic = "/tf_static" if static else "/tf"
    log = _log(topic, TF_MESSAGE, payloads, ros1)
    out = result_or_domain_error(lambda: _read_all(log, topic, TF_MESSAGE))
    assert isinstance(out, (list, LogError))


@fuzz_settings(400)
@given(
    ros1=st.booleans(),
    stamp=_stamps(),
    frames=st.tuples(FRAMES, FRAMES),
    pose=st.lists(HOSTILE_FLOATS, min_size=7, max_size=7),
    covariance=st.lists(HOSTILE_FLOATS, min_size=36, max_size=36),
)
def test_odometry_hostile_values(
    ros1: bool,
    stamp: tuple[int, int],
    frames: tuple[str, str],
    pose: list[float],
    covariance: list[float],
) -> None:
    ts = TS1 if ros1 else TS2
    t = ts.types
    zero = t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    msg = t[ODOMETRY](
        header=_header(ts, *stamp, frames[0]),
        child_frame_id=frames[1],
        pose=t["geometry_msgs/msg/PoseWithCovariance"](
            pose=t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](x=pose[0], y=pose[1], z=pose[2]),
                orientation=t["geometry_msgs/msg/Quaternion"](
                    x=pose[3], y=pose[4], z=pose[5], w=pose[6]
                ),
            ),
            covariance=np.array(covariance, np.float64),
        ),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](
            twist=t["geometry_msgs/msg/Twist"](linear=zero, angular=zero),
            covariance=np.zeros(36),
        ),
    )
    out = _check("/fuzz", ODOMETRY, [_serialize(msg, ODOMETRY, ros1)], ros1)
    if isinstance(out, list):
        (sample,) = out
        assert sample.covariance.shape == (6, 6)


# ---------------------------------------------------------------------------- PointCloud2

_KINDS = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
FIELD_NAMES = [
    "x",
    "y",
    "z",
    "intensity",
    "t",
    "time",
    "timestamp",
    "ring",
    "I",
    "Ring",
    "rgb",
    "pad",
]


def _cloud_message(
    ts: Typestore,
    fields: Sequence[tuple[str, int, int, int]],
    *,
    point_step: int,
    width: int,
    height: int,
    row_step: int,
    data: np.ndarray,
    bigendian: bool,
    stamp: tuple[int, int] = (1_700_000_000, 0),
) -> Any:
    PF = ts.types["sensor_msgs/msg/PointField"]
    return ts.types[POINT_CLOUD2](
        header=_header(ts, *stamp, "scanner"),
        height=height,
        width=width,
        fields=[PF(name=n, offset=o, datatype=d, count=c) for n, o, d, c in fields],
        is_bigendian=bigendian,
        point_step=point_step,
        row_step=row_step,
        data=np.asarray(data, dtype=np.uint8),
        is_dense=False,
    )


@st.composite
def _any_layout(draw: st.DrawFn) -> dict[str, Any]:
    """A PointCloud2 whose every header number is random: fields anywhere, any datatype
    (also unknown ones), any count, point_step, width, height, row_step and data length."""
    fields = draw(
        st.lists(
            st.tuples(
                st.sampled_from(FIELD_NAMES),
                st.one_of(st.integers(0, 40), UINT32),
                st.integers(0, 10),
                st.one_of(st.integers(0, 4), UINT32),
            ),
            max_size=7,
        )
    )
    small = st.integers(0, 6)
    return {
        "fields": fields,
        "point_step": draw(st.one_of(st.integers(0, 48), UINT32)),
        "width": draw(st.one_of(small, UINT32)),
        "height": draw(st.one_of(small, UINT32)),
        "row_step": draw(st.one_of(st.integers(0, 200), UINT32)),
        "data": np.frombuffer(draw(st.binary(max_size=300)), dtype=np.uint8),
        "bigendian": draw(st.booleans()),
        "stamp": draw(_stamps()),
    }


@fuzz_settings(1000)
@given(layout=_any_layout(), ros1=st.booleans(), messages=st.integers(1, 3))
def test_pointcloud2_any_header_gives_points_or_log_error(
    layout: dict[str, Any], ros1: bool, messages: int
) -> None:
    ts = TS1 if ros1 else TS2
    payload = _serialize(_cloud_message(ts, **layout), POINT_CLOUD2, ros1)
    out = _check("/fuzz", POINT_CLOUD2, [payload] * messages, ros1)
    assert isinstance(out, (list, LogError))


@st.composite
def _valid_cloud(draw: st.DrawFn) -> tuple[dict[str, Any], np.ndarray, dict[str, str]]:
    """A consistent PointCloud2 (random field order, types, padding, endianness, rows) and the
    structured array it holds, with hostile values in it."""
    bigendian = draw(st.booleans())
    order = ">" if bigendian else "<"
    roles = {"x": "x", "y": "y", "z": "z"}
    names = ["x", "y", "z"]
    for role, spellings in (
        ("intensity", ["intensity", "i", "reflectivity"]),
        ("ring", ["ring", "channel"]),
    ):
        if draw(st.booleans()):
            roles[role] = draw(st.sampled_from(spellings))
            names.append(roles[role])
    if draw(st.booleans()):
        names.append("rgb")  # a field lasermap does not read
    names = draw(st.permutations(names))
    fields, formats, offsets = [], [], []
    offset = 0
    for name in names:
        offset += draw(st.integers(0, 3))  # padding before the field
        datatype = draw(st.sampled_from([7, 8] if name in "xyz" else sorted(_KINDS)))
        kind = _KINDS[datatype]
        fields.append((name, offset, datatype, 1))
        formats.append(order + kind)
        offsets.append(offset)
        offset += int(kind[1:])
    point_step = offset + draw(st.integers(0, 5))
    width, height = draw(st.integers(0, 7)), draw(st.integers(1, 3))
    row_pad = draw(st.integers(0, 6)) if height > 1 else 0
    dtype = np.dtype(
        {"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step}
    )
    n = width * height
    arr = np.zeros(n, dtype)
    for name, fmt in zip(names, formats, strict=True):
        kind = np.dtype(fmt)
        if kind.kind == "f":
            elems = st.one_of(
                st.floats(-1e4, 1e4, width=32), st.sampled_from([np.nan, np.inf, -np.inf])
            )
            arr[name] = draw(st.lists(elems, min_size=n, max_size=n))
        else:
            info = np.iinfo(kind)
            arr[name] = draw(
                st.lists(st.integers(int(info.min), int(info.max)), min_size=n, max_size=n)
            )
    row = width * point_step
    rows = np.frombuffer(arr.tobytes(), np.uint8).reshape(height, row)
    padded = np.zeros((height, row + row_pad), np.uint8)
    padded[:, :row] = rows
    layout = {
        "fields": fields,
        "point_step": point_step,
        "width": width,
        "height": height,
        "row_step": row + row_pad,
        "data": padded.reshape(-1)[: (row + row_pad) * (height - 1) + row],
        "bigendian": bigendian,
    }
    return layout, arr, roles


@fuzz_settings(600)
@given(cloud=_valid_cloud(), ros1=st.booleans())
def test_pointcloud2_valid_layouts_decode_what_they_hold(
    cloud: tuple[dict[str, Any], np.ndarray, dict[str, str]], ros1: bool
) -> None:
    layout, arr, roles = cloud
    ts = TS1 if ros1 else TS2
    payload = _serialize(_cloud_message(ts, **layout), POINT_CLOUD2, ros1)
    out = _check("/fuzz", POINT_CLOUD2, [payload, payload], ros1)
    assert not isinstance(out, LogError), out
    slices, batches = out
    xyz = np.column_stack([arr[a].astype(np.float64) for a in "xyz"]).reshape(-1, 3)
    keep = np.isfinite(xyz).all(axis=1)
    for piece in slices:
        np.testing.assert_array_equal(piece.xyz, xyz[keep])
        if "intensity" in roles:
            np.testing.assert_array_equal(
                piece.intensity, arr[roles["intensity"]][keep].astype(np.float32)
            )
        if "ring" in roles:
            ring = arr[roles["ring"]][keep].astype(np.float64)
            fits = np.abs(ring) < 2**31  # NaN: -1, beyond int32: clipped (not checked here)
            np.testing.assert_array_equal(piece.ring[fits], ring[fits].astype(np.int32))
            assert (piece.ring[np.isnan(ring)] == -1).all()
        else:
            np.testing.assert_array_equal(piece.ring, np.arange(len(arr), dtype=np.int32)[keep])
    # the batch path gives the same points as the per-message path
    np.testing.assert_array_equal(
        np.concatenate([b.xyz for b in batches]).reshape(-1, 3),
        np.concatenate([s.xyz for s in slices]).reshape(-1, 3),
    )
    np.testing.assert_array_equal(
        np.concatenate([b.ring for b in batches]), np.concatenate([s.ring for s in slices])
    )


@fuzz_settings(600)
@given(
    values=st.lists(
        st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-(2**31), 2**32 - 1)),
        min_size=1,
        max_size=6,
    ),
    datatype=st.sampled_from(sorted(_KINDS)),
    sec=INT32,
    scale=st.sampled_from([None, 1.0, 1e-9]),
)
def test_pointcloud2_time_fields_with_hostile_values(
    values: list[float], datatype: int, sec: int, scale: float | None
) -> None:
    """Per-point time fields of every datatype holding extremes, NaN and inf; with a time format
    detected per message or fixed as a `Log` fixes it."""
    kind = np.dtype("<" + _KINDS[datatype])
    if kind.kind == "f":
        col = np.array([float(v) for v in values], np.float64)
        if kind.itemsize == 4:
            col = np.where(np.abs(col) > 3.4e38, np.inf, col)
    else:
        info = np.iinfo(kind)
        col = np.array(
            [int(np.clip(int(v) if np.isfinite(v) else 0, info.min, info.max)) for v in values]
        )
    n = len(col)
    dtype = np.dtype(
        {
            "names": ["x", "y", "z", "t"],
            "formats": ["<f4", "<f4", "<f4", kind],
            "offsets": [0, 4, 8, 12],
            "itemsize": 12 + kind.itemsize,
        }
    )
    arr = np.zeros(n, dtype)
    arr["t"] = col.astype(kind)
    msg = _cloud_message(
        TS2,
        [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("t", 12, datatype, 1)],
        point_step=dtype.itemsize,
        width=n,
        height=1,
        row_step=n * dtype.itemsize,
        data=np.frombuffer(arr.tobytes(), np.uint8),
        bigendian=False,
        stamp=(sec, 0),
    )
    fmt = None if scale is None else PointTimeFormat("t", relative=True, scale=scale)
    out = result_or_domain_error(lambda: decode_pointcloud2(msg, time_format=fmt))
    if not isinstance(out, LogError):
        assert np.isfinite(out.time).all()
        assert len(out) <= n


# ---------------------------------------------------------------------------- regressions
# inputs the properties above found; each raised something other than LogError before


def _one_cloud(fields: list[tuple[str, int, int, int]], data: np.ndarray, point_step: int) -> Any:
    n = len(data) // point_step if point_step else 0
    return _cloud_message(
        TS2,
        fields,
        point_step=point_step,
        width=n,
        height=1,
        row_step=n * point_step,
        data=data,
        bigendian=False,
    )


def test_pointfield_count_beyond_the_point_reads_the_first_element() -> None:
    # before: ValueError "invalid shape in fixed-type tuple" (count 2^31) or "NumPy dtype
    # descriptor requires 1036 bytes" (count 257 of float32 in a 20-byte point)
    xyz = np.array([[1.0, 2.0, 3.0]], np.float32)
    fields = [("x", 0, 7, 1), ("y", 4, 7, 2**31), ("z", 8, 7, 257)]
    piece = decode_pointcloud2(_one_cloud(fields, np.frombuffer(xyz.tobytes(), np.uint8), 12))
    np.testing.assert_array_equal(piece.xyz, [[1.0, 2.0, 3.0]])


def test_point_step_beyond_a_c_int_is_a_log_error() -> None:
    # found by the release run (LASERMAP_FUZZ_SCALE=10); before: ValueError "integer won't
    # fit into a C int" from NumPy's structured dtype
    fields = [("x", 0, 1, 0), ("y", 0, 1, 0), ("z", 0, 1, 0)]
    msg = _cloud_message(
        TS2,
        fields,
        point_step=2**31,
        width=0,
        height=0,
        row_step=0,
        data=np.zeros(0),
        bigendian=False,
    )
    with pytest.raises(LogError, match="point_step 2147483648 cannot be read"):
        decode_pointcloud2(msg)


def test_float_ring_of_nan_is_minus_one_without_a_warning() -> None:
    # before: RuntimeWarning "invalid value encountered in cast" on stderr
    arr = np.array([(1.0, 2.0, 3.0, np.nan), (1.0, 2.0, 3.0, 7.0)], dtype="<f4,<f4,<f4,<f4")
    fields = [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("ring", 12, 7, 1)]
    piece = result_or_domain_error(
        lambda: decode_pointcloud2(_one_cloud(fields, np.frombuffer(arr.tobytes(), np.uint8), 16))
    )
    assert not isinstance(piece, LogError)
    np.testing.assert_array_equal(piece.ring, [-1, 7])


@pytest.mark.parametrize("q", [(0.0, 0.0, 0.0, 0.0), (np.nan, 0.0, 0.0, 1.0)])
@pytest.mark.parametrize("static", [True, False])
def test_tf_with_a_quaternion_that_is_no_rotation_is_a_log_error(
    q: tuple[float, ...], static: bool
) -> None:
    # before: ValueError "Found zero norm quaternions" (static) / InputError "trajectory
    # contains NaN or infinite values" (dynamic, exit 4 and blaming a trajectory)
    topic = "/tf_static" if static else "/tf"
    payload = _serialize(
        tf_message(STAMP, [("base_link", "laser", (0, 0, 0), q)])(TS2), TF_MESSAGE, False
    )
    log = _log(topic, TF_MESSAGE, [payload], False)
    with pytest.raises(LogError, match=r"'base_link' → 'laser' .* is not a rigid motion"):
        _read_all(log, topic, TF_MESSAGE)


def test_laserscan_with_an_infinite_angle_increment_is_a_log_error() -> None:
    # before: RuntimeWarning "invalid value encountered in multiply" from LaserScan.angles,
    # then NaN beam directions
    msg = laserscan(STAMP, np.ones(4, np.float32), angle_increment=np.inf)(TS2)
    log = _log("/fuzz", LASER_SCAN, [_serialize(msg, LASER_SCAN, False)], False)
    with pytest.raises(LogError, match=r"angle_increment inf, .* are not a beam geometry"):
        _read_all(log, "/fuzz", LASER_SCAN)
