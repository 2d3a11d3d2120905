"""Small synthetic logs for the ingestion tests, written with rosbags' and mcap's own writers.

A log is a list of `Entry` (topic, msgtype, receive time ns, builder); the builder makes the
message for a given typestore, so the same content goes into ROS 1 (with ``Header.seq``) and
ROS 2 formats.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

TS1 = get_typestore(Stores.ROS1_NOETIC)
TS1.register(
    get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage")
)
TS2 = get_typestore(Stores.ROS2_HUMBLE)

FORMATS = ("bag", "bag-bz2", "bag-lz4", "ros2-sqlite3", "ros2-mcap", "mcap-ros2", "mcap-ros1")

Builder = Callable[[Typestore], Any]


@dataclass(frozen=True)
class Entry:
    topic: str
    msgtype: str
    t_ns: int
    build: Builder


def is_ros1(ts: Typestore) -> bool:
    return "seq" in ts.fielddefs["std_msgs/msg/Header"][1][0]


def header(ts: Typestore, stamp: float, frame: str) -> Any:
    sec = int(np.floor(stamp))
    nsec = round((stamp - sec) * 1e9)
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    T = ts.types["builtin_interfaces/msg/Time"]
    H = ts.types["std_msgs/msg/Header"]
    if is_ros1(ts):
        return H(seq=0, stamp=T(sec=sec, nanosec=nsec), frame_id=frame)
    return H(stamp=T(sec=sec, nanosec=nsec), frame_id=frame)


def laserscan(
    stamp: float,
    ranges: NDArray[np.float32],
    *,
    frame: str = "profiler",
    angle_min: float = -np.pi,
    angle_increment: float | None = None,
    time_increment: float = 1e-5,
) -> Builder:
    inc = angle_increment if angle_increment is not None else 2 * np.pi / len(ranges)

    def build(ts: Typestore) -> Any:
        return ts.types["sensor_msgs/msg/LaserScan"](
            header=header(ts, stamp, frame),
            angle_min=angle_min,
            angle_max=angle_min + inc * (len(ranges) - 1),
            angle_increment=inc,
            time_increment=time_increment,
            scan_time=0.025,
            range_min=0.1,
            range_max=30.0,
            ranges=np.asarray(ranges, dtype=np.float32),
            intensities=np.arange(len(ranges), dtype=np.float32),
        )

    return build


# (name, numpy kind, PointField datatype)
_DT = {"i1": 1, "u1": 2, "i2": 3, "u2": 4, "i4": 5, "u4": 6, "f4": 7, "f8": 8}


def pointcloud(
    stamp: float,
    columns: dict[str, NDArray[Any]],
    *,
    frame: str = "scanner",
    bigendian: bool = False,
    padding: int = 0,
    height: int = 1,
) -> Builder:
    """A PointCloud2 with one field per column (dtype kept), ``padding`` bytes after each field."""
    n = len(next(iter(columns.values())))
    order = ">" if bigendian else "<"
    names, formats, offsets = [], [], []
    offset = 0
    for name, col in columns.items():
        kind = np.asarray(col).dtype.str[1:]
        names.append(name)
        formats.append(order + kind)
        offsets.append(offset)
        offset += np.dtype(kind).itemsize + padding
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": offset})
    arr = np.zeros(n, dtype=dtype)
    for name, col in columns.items():
        arr[name] = col
    data = np.frombuffer(arr.tobytes(), dtype=np.uint8)

    def build(ts: Typestore) -> Any:
        PF = ts.types["sensor_msgs/msg/PointField"]
        fields = [
            PF(name=nm, offset=off, datatype=_DT[np.dtype(f[1:]).str[1:]], count=1)
            for nm, off, f in zip(names, offsets, formats, strict=True)
        ]
        return ts.types["sensor_msgs/msg/PointCloud2"](
            header=header(ts, stamp, frame),
            height=height,
            width=n // height,
            fields=fields,
            is_bigendian=bigendian,
            point_step=offset,
            row_step=offset * (n // height),
            data=data.copy(),
            is_dense=False,
        )

    return build


def tf_message(
    stamp: float, edges: Sequence[tuple[str, str, Sequence[float], Sequence[float]]]
) -> Builder:
    """(parent, child, translation xyz, quaternion xyzw) per transform."""

    def build(ts: Typestore) -> Any:
        V = ts.types["geometry_msgs/msg/Vector3"]
        Q = ts.types["geometry_msgs/msg/Quaternion"]
        Tr = ts.types["geometry_msgs/msg/Transform"]
        TS = ts.types["geometry_msgs/msg/TransformStamped"]
        return ts.types["tf2_msgs/msg/TFMessage"](
            transforms=[
                TS(
                    header=header(ts, stamp, parent),
                    child_frame_id=child,
                    transform=Tr(
                        translation=V(x=t[0], y=t[1], z=t[2]),
                        rotation=Q(x=q[0], y=q[1], z=q[2], w=q[3]),
                    ),
                )
                for parent, child, t, q in edges
            ]
        )

    return build


def joint_state(stamp: float, names: Sequence[str], positions: Sequence[float]) -> Builder:
    def build(ts: Typestore) -> Any:
        return ts.types["sensor_msgs/msg/JointState"](
            header=header(ts, stamp, ""),
            name=list(names),
            position=np.asarray(positions, dtype=np.float64),
            velocity=np.zeros(len(names)),
            effort=np.zeros(0),
        )

    return build


def imu(stamp: float) -> Builder:
    def build(ts: Typestore) -> Any:
        V = ts.types["geometry_msgs/msg/Vector3"]
        Q = ts.types["geometry_msgs/msg/Quaternion"]
        return ts.types["sensor_msgs/msg/Imu"](
            header=header(ts, stamp, "imu"),
            orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=np.zeros(9),
            angular_velocity=V(x=0.1, y=0.2, z=0.3),
            angular_velocity_covariance=np.zeros(9),
            linear_acceleration=V(x=0.0, y=0.0, z=9.81),
            linear_acceleration_covariance=np.zeros(9),
        )

    return build


def odometry(stamp: float, x: float) -> Builder:
    def build(ts: Typestore) -> Any:
        P = ts.types["geometry_msgs/msg/Point"]
        Q = ts.types["geometry_msgs/msg/Quaternion"]
        V = ts.types["geometry_msgs/msg/Vector3"]
        pose = ts.types["geometry_msgs/msg/PoseWithCovariance"](
            pose=ts.types["geometry_msgs/msg/Pose"](
                position=P(x=x, y=0.0, z=0.0), orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0)
            ),
            covariance=np.arange(36, dtype=np.float64),
        )
        twist = ts.types["geometry_msgs/msg/TwistWithCovariance"](
            twist=ts.types["geometry_msgs/msg/Twist"](
                linear=V(x=0.0, y=0.0, z=0.0), angular=V(x=0.0, y=0.0, z=0.0)
            ),
            covariance=np.zeros(36),
        )
        return ts.types["nav_msgs/msg/Odometry"](
            header=header(ts, stamp, "odom"), child_frame_id="base_link", pose=pose, twist=twist
        )

    return build


def write_log(path: Path, fmt: str, entries: Sequence[Entry]) -> Path:
    """Write ``entries`` (sorted by receive time) as ``fmt`` (one of `FORMATS`) at ``path``."""
    entries = sorted(entries, key=lambda e: e.t_ns)
    topics: dict[str, str] = {}
    for e in entries:
        topics.setdefault(e.topic, e.msgtype)
    if fmt.startswith("bag"):
        from rosbags.rosbag1 import Writer as Writer1

        path = path.with_suffix(".bag")
        w1 = Writer1(path)
        if fmt == "bag-bz2":
            w1.set_compression(Writer1.CompressionFormat.BZ2)
        elif fmt == "bag-lz4":
            w1.set_compression(Writer1.CompressionFormat.LZ4)
        with w1:
            conns = {t: w1.add_connection(t, m, typestore=TS1) for t, m in topics.items()}
            for e in entries:
                w1.write(conns[e.topic], e.t_ns, TS1.serialize_ros1(e.build(TS1), e.msgtype))
        return path
    if fmt.startswith("ros2"):
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

        plugin = StoragePlugin.MCAP if fmt == "ros2-mcap" else StoragePlugin.SQLITE3
        with Writer2(path, version=9, storage_plugin=plugin) as w2:
            conns2 = {t: w2.add_connection(t, m, typestore=TS2) for t, m in topics.items()}
            for e in entries:
                w2.write(conns2[e.topic], e.t_ns, TS2.serialize_cdr(e.build(TS2), e.msgtype))
        return path
    from mcap.writer import Writer as McapWriter

    ros1 = fmt == "mcap-ros1"
    ts = TS1 if ros1 else TS2
    path = path.with_suffix(".mcap")
    with open(path, "wb") as stream:
        w = McapWriter(stream)
        w.start(profile="ros1" if ros1 else "ros2", library="lasermap-tests")
        channels = {}
        for topic, msgtype in topics.items():
            name = msgtype.replace("/msg/", "/") if ros1 else msgtype
            text = ts.generate_msgdef(msgtype, ros_version=1 if ros1 else 2)[0]
            sid = w.register_schema(
                name=name, encoding="ros1msg" if ros1 else "ros2msg", data=text.encode()
            )
            channels[topic] = w.register_channel(
                topic=topic, message_encoding="ros1" if ros1 else "cdr", schema_id=sid
            )
        for e in entries:
            msg = e.build(ts)
            data = ts.serialize_ros1(msg, e.msgtype) if ros1 else ts.serialize_cdr(msg, e.msgtype)
            w.add_message(channels[e.topic], log_time=e.t_ns, data=bytes(data), publish_time=e.t_ns)
        w.finish()
    return path
