"""Rewriting a log with messages added: ``copy_log(log, out, added)`` → ``OUT.bag`` / ``OUT.mcap``.

Every message of the input is copied as it was serialised (converted between ROS 1 and CDR by
rosbags when the output's wire format differs), in receive-time order; a callback sees the
messages of the topics it asks for and returns messages to add at the same receive time
(virtual scans next to their depth image). Added messages are built for the output's
typestore (ROS 1 Noetic for ``.bag``, ROS 2 Humble CDR for ``.mcap``). The output is written
under a temporary name and renamed when complete (`lasermap_cli.io.atomic`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from lasermap_cli.errors import ExportError, LogError
from lasermap_cli.io.atomic import atomic_path
from lasermap_cli.io.logs import LASER_SCAN, TF_MESSAGE, Log
from lasermap_cli.io.records import LaserScan

__all__ = [
    "OUTPUT_SUFFIXES",
    "Added",
    "copy_log",
    "laser_scan_message",
    "output_typestore",
    "static_tf_message",
]

logger = logging.getLogger(__name__)
OUTPUT_SUFFIXES = (".bag", ".mcap")
_TF_MSGDEF_ROS1 = "geometry_msgs/TransformStamped[] transforms\n"


@dataclass(frozen=True)
class Added:
    """A message to add: ``build(typestore)`` makes it for the output's typestore."""

    topic: str
    msgtype: str
    t_ns: int
    build: Callable[[Any], Any]


def output_typestore(path: Path) -> tuple[Any, str]:
    """(typestore, wire format) of an output log named ``path``: ``.bag`` ROS 1, ``.mcap`` CDR."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if path.suffix == ".bag":
        store = get_typestore(Stores.ROS1_NOETIC)
        if TF_MESSAGE not in store.types:
            store.register(get_types_from_msg(_TF_MSGDEF_ROS1, TF_MESSAGE))
        return store, "ros1"
    if path.suffix == ".mcap":
        return get_typestore(Stores.ROS2_HUMBLE), "cdr"
    raise ExportError(f"output {path.name}: name a .bag (ROS 1) or .mcap (ROS 2) file")


def _header(store: Any, stamp: float, frame: str) -> Any:
    sec = math.floor(stamp)
    nsec = round((stamp - sec) * 1e9)
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    time = store.types["builtin_interfaces/msg/Time"](sec=int(sec), nanosec=int(nsec))
    header = store.types["std_msgs/msg/Header"]
    if "seq" in dict(store.fielddefs["std_msgs/msg/Header"][1]):
        return header(seq=0, stamp=time, frame_id=frame)
    return header(stamp=time, frame_id=frame)


def laser_scan_message(store: Any, scan: LaserScan) -> Any:
    """A ``sensor_msgs/LaserScan`` of ``store`` holding ``scan``."""
    return store.types[LASER_SCAN](
        header=_header(store, scan.stamp, scan.frame_id), **scan.message_fields()
    )


def static_tf_message(
    store: Any, stamp: float, edges: Iterable[tuple[str, str, NDArray[np.float64]]]
) -> Any:
    """A ``tf2_msgs/TFMessage`` of ``store`` with one ``T_parent_child`` per (parent, child, T)."""
    t = store.types
    transforms = []
    for parent, child, T in edges:
        q = Rotation.from_matrix(T[:3, :3]).as_quat()
        transforms.append(
            t["geometry_msgs/msg/TransformStamped"](
                header=_header(store, stamp, parent),
                child_frame_id=child,
                transform=t["geometry_msgs/msg/Transform"](
                    translation=t["geometry_msgs/msg/Vector3"](
                        x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])
                    ),
                    rotation=t["geometry_msgs/msg/Quaternion"](
                        x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
                    ),
                ),
            )
        )
    return t[TF_MESSAGE](transforms=transforms)


class _Sink:
    """One output log being written: a connection (bag) or channel (MCAP) per topic."""

    def __init__(self, writer: Any, kind: str) -> None:
        self.writer = writer
        self.kind = kind
        self.channels: dict[str, Any] = {}
        self.schemas: dict[str, int] = {}
        self.seq = 0

    def channel(self, topic: str, msgtype: str, store: Any) -> Any:
        if topic in self.channels:
            return self.channels[topic]
        latched = topic == "/tf_static"
        if self.kind == "ros1":
            conn = self.writer.add_connection(
                topic, msgtype, typestore=store, latching=1 if latched else None
            )
        else:
            if msgtype not in self.schemas:
                msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
                self.schemas[msgtype] = self.writer.register_schema(
                    name=msgtype, encoding="ros2msg", data=msgdef.encode("utf-8")
                )
            metadata = (
                {
                    "offered_qos_profiles": "- history: 1\n  depth: 1\n  reliability: 1\n  durability: 1\n"
                }
                if latched
                else {}
            )
            conn = self.writer.register_channel(
                topic=topic,
                message_encoding="cdr",
                schema_id=self.schemas[msgtype],
                metadata=metadata,
            )
        self.channels[topic] = conn
        return conn

    def write(self, topic: str, msgtype: str, store: Any, t_ns: int, data: bytes) -> None:
        conn = self.channel(topic, msgtype, store)
        if self.kind == "ros1":
            self.writer.write(conn, t_ns, data)
        else:
            self.writer.add_message(
                channel_id=conn, log_time=t_ns, publish_time=t_ns, data=data, sequence=self.seq
            )
        self.seq += 1


@contextmanager
def _open_sink(path: Path, kind: str) -> Iterator[_Sink]:
    with atomic_path(path) as tmp:
        if kind == "ros1":
            from rosbags.rosbag1 import Writer, WriterError

            tmp.unlink()
            try:
                with Writer(tmp) as writer:
                    yield _Sink(writer, kind)
            except WriterError as err:
                raise ExportError(f"cannot write {path}: {err}") from err
        else:
            from mcap.writer import Writer as McapWriter

            with tmp.open("wb") as stream:
                mcap = McapWriter(stream)
                mcap.start(profile="ros2", library="lasermap depth2scan")
                yield _Sink(mcap, kind)
                mcap.finish()


def _convert(
    raw: Any, msgtype: str, store: Any, wire: str, store_out: Any, kind: str
) -> tuple[bytes, Any]:
    """The message's bytes in the output's wire format, and the typestore that defines them.
    rosbags converts with ROS 2 type definitions on both sides (the ROS 1 header's ``seq`` is
    dropped or added), so ROS 1 → CDR uses the output's (Humble) store; a converted message is
    defined by the output's store (a ROS 1 definition generated from ROS 2 types would carry
    another MD5 than the added messages of the same type)."""
    if wire == kind:
        return bytes(raw), store
    defined = store_out if msgtype in store_out.types else store
    try:
        if wire == "ros1":
            return bytes(store_out.ros1_to_cdr(raw, msgtype)), defined
        return bytes(store.cdr_to_ros1(raw, msgtype)), defined
    except Exception as err:  # unknown type, a definition that differs: rosbags' many kinds
        raise ExportError(
            f"cannot convert a {msgtype} message from {wire} to {kind} ({err}); "
            f"write a {'.bag' if wire == 'ros1' else '.mcap'} instead"
        ) from err


def copy_log(
    log: Log,
    out: Path,
    added: Callable[[str, int, Any], list[Added]],
    *,
    watch: Iterable[str] = (),
    first: Iterable[Added] = (),
    progress: Callable[[int], None] | None = None,
) -> int:
    """Write ``log``'s messages and the added ones into ``out`` (.bag or .mcap); returns the
    number of messages written. ``first`` are written before everything (e.g. a static tf);
    ``added(topic, t_ns, message)`` is called with each decoded message of the ``watch``
    topics. Cross-format copies convert ROS 1 ↔ CDR bytes (`ExportError` for a type that does
    not convert); topics that hold no ROS messages are left out, warned."""
    if out.resolve() == log.path.resolve():
        raise ExportError(f"output {out} is the input log; name another file")
    store_out, kind = output_typestore(out)
    watched = set(watch)
    codecs: dict[str, tuple[Any, str]] = {}
    for t, info in log.topics().items():
        if not info.count:
            continue
        try:
            codecs[t] = log.codec(t)
        except LogError as err:  # e.g. JSON channels of an MCAP file: not ROS messages
            logger.warning("not copied: %s", err)
    topics = list(codecs)
    written = 0

    def put(sink: _Sink, message: Added) -> None:
        msg = message.build(store_out)
        data = (
            store_out.serialize_ros1(msg, message.msgtype)
            if kind == "ros1"
            else store_out.serialize_cdr(msg, message.msgtype)
        )
        sink.write(message.topic, message.msgtype, store_out, message.t_ns, bytes(data))

    with _open_sink(out, kind) as sink:
        for message in first:
            put(sink, message)
            written += 1
        for topic, t_ns, raw in log.raw_messages(topics):
            store, wire = codecs[topic]
            msgtype = log.topics()[topic].msgtype
            data, store = _convert(raw, msgtype, store, wire, store_out, kind)
            sink.write(topic, msgtype, store, t_ns, data)
            written += 1
            if topic in watched:
                for message in added(topic, t_ns, log.decode(topic, raw, t_ns)):
                    put(sink, message)
                    written += 1
            if progress is not None:
                progress(1)
    return written
