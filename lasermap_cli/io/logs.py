"""Open any log lasermap reads: ``open_log(path) -> Log``.

Formats:

- ROS 1 ``.bag`` (uncompressed, bz2 or lz4 chunks) and ROS 2 bag directories (sqlite3 or
  MCAP storage, ``metadata.yaml``) are read with ``rosbags.highlevel.AnyReader``.
- CARMEN text logs (``.log``/``.clf``, plain or gzip; `lasermap_cli.io.carmen`) look like a log
  with one ``sensor_msgs/LaserScan`` topic per laser (``/scan`` in frame ``laser`` for the front
  one), ``/odom`` (``nav_msgs/Odometry``) when the log's odometry is usable, and no tf:
  `_CarmenBackend` serves the parsed records as rosbags message objects, so everything below
  (topics, time checks, decoders) treats them as any other log.
- Standalone ``.mcap`` files (profile ``ros2`` with CDR messages, or ``ros1``) are read with
  ``mcap.reader.make_reader``; their schemas (``ros2msg``/``ros1msg``/IDL text) are registered
  in a rosbags typestore and messages decoded with it. We use rosbags' deserialisers rather
  than the mcap_ros1/mcap_ros2 decoders so that every format yields the *same* message objects
  (one set of decoders in `lasermap_cli.io.messages`), and because rosbags' generated
  deserialisers are fast (numeric arrays become NumPy views, no per-element Python work).

Everything streams: messages are read chunk by chunk and never held all at once. Errors are
`LogError` with one line: missing path, not a bag, truncated/corrupt file, unknown topic
(listing the topics), wrong message type (saying which it has and which was expected).
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import os
import re
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.errors import LasermapError, LogError
from lasermap_cli.io.messages import (
    PointTimeFormat,
    SliceBatch,
    cloud_layout,
    decode_imu,
    decode_joint_state,
    decode_laserscan,
    decode_odometry,
    decode_pointcloud2,
    decode_pointcloud2_batch,
    decode_tf,
    detect_point_time_format,
    frame_name,
)
from lasermap_cli.io.records import (
    ImuSample,
    JointStateSample,
    LaserScan,
    OdometrySample,
    PointSlice,
    TransformSample,
)
from lasermap_cli.io.tf import TransformBuffer

__all__ = [
    "IMU",
    "JOINT_STATE",
    "LASER_SCAN",
    "ODOMETRY",
    "POINT_CLOUD2",
    "TF_MESSAGE",
    "DetectedTopics",
    "Log",
    "TopicInfo",
    "detect_topics",
    "normalize_msgtype",
    "open_log",
]

logger = logging.getLogger(__name__)

LASER_SCAN = "sensor_msgs/msg/LaserScan"
POINT_CLOUD2 = "sensor_msgs/msg/PointCloud2"
JOINT_STATE = "sensor_msgs/msg/JointState"
IMU = "sensor_msgs/msg/Imu"
ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
TF_TOPICS = ("/tf", "/tf_static")
BASE_FRAME = "base_link"

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_ROS1_MAGIC = b"#ROSBAG V2.0"


def normalize_msgtype(name: str) -> str:
    """``sensor_msgs/LaserScan`` → ``sensor_msgs/msg/LaserScan`` (ROS 2 style, as rosbags)."""
    parts = name.strip().split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return name.strip()


@dataclass(frozen=True)
class TopicInfo:
    """One topic: message type (``pkg/msg/Type``), count and receive times (log time, s)."""

    name: str
    msgtype: str
    count: int
    first: float
    last: float

    @property
    def rate_hz(self) -> float:
        """Mean message rate over the topic's span (0 with fewer than two messages)."""
        span = self.last - self.first
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0


# ============================================================================ backends
Deserialize = Callable[[bytes | memoryview], Any]
RawMessage = tuple[str, int, Any]  # topic, receive time ns, raw bytes


@dataclass
class _Channel:
    topic: str
    msgtype: str
    count: int
    first_ns: int | None = None
    last_ns: int | None = None
    handles: list[Any] = field(default_factory=list)  # backend's connections/channel ids


class _Backend:
    kind = "?"

    def __init__(self, path: Path) -> None:
        self.path = path
        self.channels: dict[str, _Channel] = {}

    def raw(
        self, topics: Sequence[str], start_ns: int | None, stop_ns: int | None
    ) -> Iterator[RawMessage]:
        raise NotImplementedError

    def deserializer(self, topic: str) -> Deserialize:
        raise NotImplementedError

    def decodable(self, topic: str) -> bool:
        """False for topics whose messages are not ROS 1/ROS 2 encoded (e.g. JSON in MCAP)."""
        return True

    def codec(self, topic: str) -> tuple[Any, str]:
        """The typestore that defines ``topic``'s type and its wire format (``ros1``/``cdr``)."""
        raise LogError(f"{self.path.name}: a {self.kind} log holds no serialised messages")

    def fill_times(self) -> None:
        """Fill first_ns/last_ns of every channel (cheaply from indexes when possible)."""
        missing = [c.topic for c in self.channels.values() if c.first_ns is None and c.count]
        if not missing:
            return
        logger.debug("scanning %s for receive times of %s", self.path, missing)
        for topic, t_ns, _ in self.raw(missing, None, None):
            ch = self.channels[topic]
            ch.first_ns = t_ns if ch.first_ns is None else min(ch.first_ns, t_ns)
            ch.last_ns = t_ns if ch.last_ns is None else max(ch.last_ns, t_ns)

    def close(self) -> None:
        raise NotImplementedError


class _RosbagsBackend(_Backend):
    """ROS 1 bags and ROS 2 bag directories through rosbags' AnyReader."""

    def __init__(self, path: Path, kind: str) -> None:
        super().__init__(path)
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        self.kind = kind
        store = Stores.ROS1_NOETIC if kind == "ros1-bag" else Stores.LATEST
        try:
            self.reader = AnyReader([path], default_typestore=get_typestore(store))
            self.reader.open()
        except Exception as err:  # rosbags raises many kinds on damaged files
            raise LogError(_corrupt(path, err)) from err
        for conn in self.reader.connections:
            msgtype = normalize_msgtype(conn.msgtype)
            ch = self.channels.setdefault(conn.topic, _Channel(conn.topic, msgtype, 0))
            ch.count += int(conn.msgcount)
            ch.handles.append(conn)
        self._index_times()

    def _index_times(self) -> None:
        """Receive times from the ROS 1 index, the sqlite3 table or the MCAP message indexes."""
        try:
            sub = self.reader.readers[0]
            indexes = getattr(sub, "indexes", None)
            if isinstance(indexes, dict):  # ROS 1 bag: per-connection index in memory
                for ch in self.channels.values():
                    times = [i.time for c in ch.handles for i in indexes.get(c.id, ())[:1]]
                    times += [i.time for c in ch.handles for i in indexes.get(c.id, ())[-1:]]
                    if times:
                        ch.first_ns, ch.last_ns = min(times), max(times)
                return
            storages = getattr(getattr(sub, "storage", None), "storages", None) or [
                getattr(sub, "storage", None)
            ]
            for storage in storages:
                dbconn = getattr(storage, "dbconn", None)
                if dbconn is not None:
                    rows = dbconn.execute(
                        "SELECT topics.name, MIN(messages.timestamp), MAX(messages.timestamp) "
                        "FROM messages JOIN topics ON messages.topic_id = topics.id "
                        "GROUP BY topics.name"
                    ).fetchall()
                    self._merge_times({r[0]: (int(r[1]), int(r[2])) for r in rows})
                elif storage is not None and str(getattr(storage, "path", "")).endswith(".mcap"):
                    with open(storage.path, "rb") as stream:
                        self._merge_times(_mcap_index_times(stream)[0])
        except Exception as err:  # indexes are an optimisation; fill_times scans instead
            logger.debug("no index times for %s: %s", self.path, err)

    def _merge_times(self, times: dict[str, tuple[int, int]]) -> None:
        for topic, (lo, hi) in times.items():
            ch = self.channels.get(topic)
            if ch is None:
                continue
            ch.first_ns = lo if ch.first_ns is None else min(ch.first_ns, lo)
            ch.last_ns = hi if ch.last_ns is None else max(ch.last_ns, hi)

    def raw(
        self, topics: Sequence[str], start_ns: int | None, stop_ns: int | None
    ) -> Iterator[RawMessage]:
        conns = [c for t in topics for c in self.channels[t].handles]
        if not conns:
            return
        for conn, t_ns, data in self.reader.messages(conns, start=start_ns, stop=stop_ns):
            yield conn.topic, t_ns, data

    def deserializer(self, topic: str) -> Deserialize:
        conn = self.channels[topic].handles[0]
        store = self.reader.typestore
        msgtype = conn.msgtype
        if self.reader.is2:
            return lambda raw: store.deserialize_cdr(raw, msgtype)
        return lambda raw: store.deserialize_ros1(raw, msgtype)

    def codec(self, topic: str) -> tuple[Any, str]:
        return self.reader.typestore, "cdr" if self.reader.is2 else "ros1"

    def close(self) -> None:
        self.reader.close()


def _mcap_index_times(
    stream: Any, summary: Any = None
) -> tuple[dict[str, tuple[int, int]], dict[str, int]]:
    """Per-topic (first, last) log time and message count from an MCAP's message indexes."""
    from mcap.exceptions import EndOfFile
    from mcap.reader import make_reader
    from mcap.records import MessageIndex
    from mcap.stream_reader import StreamReader

    if summary is None:
        stream.seek(0)
        summary = make_reader(stream).get_summary()
    if summary is None or not summary.chunk_indexes:
        return {}, {}
    lo: dict[str, int] = {}
    hi: dict[str, int] = {}
    counts: dict[str, int] = {}
    for chunk in summary.chunk_indexes:
        if not chunk.message_index_length:
            continue
        stream.seek(chunk.chunk_start_offset + chunk.chunk_length)
        data = stream.read(chunk.message_index_length)
        records = StreamReader(io.BytesIO(data), skip_magic=True).records
        with contextlib.suppress(EndOfFile):
            for record in records:
                if not isinstance(record, MessageIndex) or not record.records:
                    continue
                topic = summary.channels[record.channel_id].topic
                times = [r[0] for r in record.records]
                lo[topic] = min(lo.get(topic, times[0]), min(times))
                hi[topic] = max(hi.get(topic, times[0]), max(times))
                counts[topic] = counts.get(topic, 0) + len(times)
    return {t: (lo[t], hi[t]) for t in lo}, counts


class _McapBackend(_Backend):
    """Standalone MCAP files (ROS 2 CDR or ROS 1 messages) through the mcap library."""

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        from mcap.reader import make_reader
        from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

        try:
            self.stream = open(path, "rb")  # noqa: SIM115 (closed in close())
        except OSError as err:
            raise LogError(f"cannot open {path}: {err.strerror or err}") from err
        try:
            self.reader = make_reader(self.stream)
            summary = self.reader.get_summary()
            if summary is None:
                raise LogError(
                    f"{path.name}: MCAP file without a summary section (unfinished recording?); "
                    "repair it with `mcap recover`"
                )
            self.summary = summary
            self.profile = self.reader.get_header().profile
            typs: dict[str, Any] = {}
            self.encodings: dict[str, str] = {}
            self.msgtypes: dict[str, str] = {}
            for schema in summary.schemas.values():
                text = schema.data.decode("utf-8")
                name = normalize_msgtype(schema.name)
                if schema.encoding in ("ros2msg", "ros1msg"):
                    typs.update(get_types_from_msg(text, name))
                elif schema.encoding in ("ros2idl", "omgidl"):
                    sep = "=" * 80 + "\n"
                    for part in text.split(sep) if text.startswith(sep) else [text]:
                        if part.startswith("IDL: "):
                            part = part.split("\n", 1)[1]
                        if part.strip():
                            typs.update(get_types_from_idl(part))
            self.typestore = get_typestore(Stores.EMPTY)
            self.typestore.register(typs)
            stats = summary.statistics
            index_times, index_counts = _mcap_index_times(self.stream, summary)
            for cid, channel in sorted(summary.channels.items()):
                channel_schema = summary.schemas.get(channel.schema_id)
                msgtype = normalize_msgtype(channel_schema.name) if channel_schema else "unknown"
                count = (
                    stats.channel_message_counts.get(cid, 0)
                    if stats is not None
                    else index_counts.get(channel.topic, 0)
                )
                ch = self.channels.setdefault(channel.topic, _Channel(channel.topic, msgtype, 0))
                ch.count += int(count)
                ch.handles.append(cid)
                self.encodings[channel.topic] = channel.message_encoding
                self.msgtypes[channel.topic] = msgtype
            for topic, (lo, hi) in index_times.items():
                if topic in self.channels:
                    self.channels[topic].first_ns, self.channels[topic].last_ns = lo, hi
        except LasermapError:
            self.stream.close()
            raise
        except Exception as err:
            self.stream.close()
            raise LogError(_corrupt(path, err)) from err

    @property
    def kind(self) -> str:  # type: ignore[override]
        return f"mcap-{self.profile}" if self.profile else "mcap"

    def raw(
        self, topics: Sequence[str], start_ns: int | None, stop_ns: int | None
    ) -> Iterator[RawMessage]:
        if not topics:
            return
        for _, channel, message in self.reader.iter_messages(
            topics=list(topics),
            starting_at=start_ns,
            ending_before=stop_ns,
            log_time_order=True,
        ):
            yield channel.topic, message.log_time, message.data

    def decodable(self, topic: str) -> bool:
        return self.encodings.get(topic, "") in ("cdr", "ros1") and self.msgtypes.get(
            topic, ""
        ) in set(self.typestore.fielddefs)

    def deserializer(self, topic: str) -> Deserialize:
        encoding = self.encodings.get(topic, "")
        msgtype = self.msgtypes[topic]
        store = self.typestore
        if encoding == "cdr":
            return lambda raw: store.deserialize_cdr(raw, msgtype)
        if encoding == "ros1":
            return lambda raw: store.deserialize_ros1(raw, msgtype)
        raise LogError(
            f"{self.path.name}: topic {topic!r} uses message encoding {encoding!r}; "
            "lasermap reads 'cdr' (ROS 2) and 'ros1'"
        )

    def codec(self, topic: str) -> tuple[Any, str]:
        encoding = self.encodings.get(topic, "")
        if not self.decodable(topic):
            raise LogError(
                f"{self.path.name}: topic {topic!r} ({encoding or '?'}) is not a ROS message"
            )
        return self.typestore, encoding

    def close(self) -> None:
        self.stream.close()


class _CarmenBackend(_Backend):
    """A CARMEN log (`read_carmen`): its lasers as LaserScan topics and its usable odometry as
    an Odometry topic, served in receive-time order as rosbags message objects (the reference
    poses stay in `CarmenLog`)."""

    kind = "carmen"

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        from rosbags.typesys import Stores, get_typestore

        from lasermap_cli.io.carmen import ODOMETRY_TOPIC, read_carmen

        log = read_carmen(path)
        self.types = get_typestore(Stores.LATEST).types
        self.records: dict[str, list[tuple[int, Any]]] = {}
        for topic, laser in log.lasers.items():
            self.records[topic] = [
                (round(t * 1e9), scan) for t, scan in zip(laser.receive, laser.scans, strict=True)
            ]
        if log.odometry:
            self.records[ODOMETRY_TOPIC] = [
                (round(t * 1e9), sample)
                for t, sample in zip(log.odometry_receive, log.odometry, strict=True)
            ]
        for topic, rows in self.records.items():
            msgtype = ODOMETRY if topic == ODOMETRY_TOPIC else LASER_SCAN
            self.channels[topic] = _Channel(topic, msgtype, len(rows), rows[0][0], rows[-1][0])

    def raw(
        self, topics: Sequence[str], start_ns: int | None, stop_ns: int | None
    ) -> Iterator[RawMessage]:
        import heapq

        lo = -(2**63) if start_ns is None else start_ns
        hi = 2**63 if stop_ns is None else stop_ns
        streams = [[(t, topic, r) for t, r in self.records[topic]] for topic in topics]
        for t_ns, topic, record in heapq.merge(*streams, key=lambda row: row[0]):
            if lo <= t_ns < hi:
                yield topic, t_ns, record

    def deserializer(self, topic: str) -> Deserialize:
        return (
            self._odometry_message
            if self.channels[topic].msgtype == ODOMETRY
            else self._scan_message
        )

    def _header(self, stamp: float, frame: str) -> Any:
        sec = math.floor(stamp)
        time = self.types["builtin_interfaces/msg/Time"](
            sec=sec, nanosec=round((stamp - sec) * 1e9)
        )
        return self.types["std_msgs/msg/Header"](stamp=time, frame_id=frame)

    def _scan_message(self, scan: Any) -> Any:  # a LaserScan record
        return self.types[LASER_SCAN](
            header=self._header(scan.stamp, scan.frame_id), **scan.message_fields()
        )

    def _odometry_message(self, o: Any) -> Any:
        t = self.types
        x, y, z = (float(v) for v in o.translation)
        qx, qy, qz, qw = (float(v) for v in o.rotation_xyzw)
        pose = t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=x, y=y, z=z),
            orientation=t["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
        )
        zero = t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        return t[ODOMETRY](
            header=self._header(o.stamp, o.frame_id),
            child_frame_id=o.child_frame,
            pose=t["geometry_msgs/msg/PoseWithCovariance"](
                pose=pose, covariance=o.covariance.ravel()
            ),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](
                twist=t["geometry_msgs/msg/Twist"](linear=zero, angular=zero),
                covariance=np.zeros(36),
            ),
        )

    def close(self) -> None:
        self.records = {}


def _corrupt(path: Path, err: BaseException) -> str:
    detail = str(err).strip().splitlines()[0] if str(err).strip() else err.__class__.__name__
    detail = re.sub(r"\(\s*['\"](.*?)['\"],?\s*\)", r"\1", detail)
    if path.suffix == ".bag":
        hint = "; `rosbag reindex` may repair a truncated bag"
    elif path.suffix == ".mcap" or (path.is_dir() and any(path.glob("*.mcap"))):
        hint = "; `mcap recover` may repair a truncated MCAP file"
    else:
        hint = ""
    return f"cannot read {path}: {detail} (truncated or corrupt log?){hint}"


# ============================================================================ Log


class Log:
    """An open log (use as a context manager). Times are receive (log) times in seconds."""

    def __init__(self, path: Path, backend: _Backend) -> None:
        self.path = path
        self._backend = backend
        self._deser: dict[str, Deserialize] = {}
        self._time_formats: dict[str, PointTimeFormat] = {}
        self._topics: dict[str, TopicInfo] | None = None
        self._tf: TransformBuffer | None = None
        self._closed = False

    # ------------------------------------------------------------------ lifetime
    def __enter__(self) -> Log:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Close the log's files (again: no-op)."""
        if not self._closed:
            self._closed = True
            self._backend.close()

    @property
    def format(self) -> str:
        """``ros1-bag``, ``ros2-sqlite3``, ``ros2-mcap``, ``mcap-ros2``, ``mcap-ros1`` (``mcap`` for
        an MCAP file without a profile)."""
        return self._backend.kind

    # ------------------------------------------------------------------ topics
    def topics(self) -> dict[str, TopicInfo]:
        """Topic name → `TopicInfo`, sorted by name."""
        if self._topics is None:
            self._backend.fill_times()
            out = {}
            for name in sorted(self._backend.channels):
                ch = self._backend.channels[name]
                first = (ch.first_ns or 0) * 1e-9
                last = (ch.last_ns if ch.last_ns is not None else ch.first_ns or 0) * 1e-9
                out[name] = TopicInfo(name, ch.msgtype, ch.count, first, last)
            self._topics = out
        return self._topics

    @property
    def start(self) -> float:
        """Receive time of the first message (s)."""
        infos = [t for t in self.topics().values() if t.count]
        return min((t.first for t in infos), default=0.0)

    @property
    def end(self) -> float:
        """Receive time of the last message (s)."""
        infos = [t for t in self.topics().values() if t.count]
        return max((t.last for t in infos), default=0.0)

    def topic(self, name: str, expected: str | Sequence[str] | None = None) -> TopicInfo:
        """The `TopicInfo` of ``name``; `LogError` if absent or not of an ``expected`` type."""
        topics = self.topics()
        info = topics.get(name)
        if info is None:
            listed = ", ".join(topics) or "none"
            raise LogError(f"{self.path.name}: no topic {name!r} (topics: {listed})")
        if expected is not None:
            wanted = [expected] if isinstance(expected, str) else list(expected)
            if info.msgtype not in wanted:
                raise LogError(
                    f"{self.path.name}: topic {name!r} has type {info.msgtype}, "
                    f"expected {' or '.join(wanted)}"
                )
        return info

    def topics_of_type(self, msgtype: str) -> list[str]:
        return [t.name for t in self.topics().values() if t.msgtype == msgtype]

    # ------------------------------------------------------------------ messages
    def messages(
        self,
        topics: str | Iterable[str] | None = None,
        *,
        start: float | None = None,
        end: float | None = None,
    ) -> Iterator[tuple[str, float, Any]]:
        """(topic, receive time s, rosbags message) in receive-time order.

        ``topics`` None: every topic lasermap can decode (ROS 1/ROS 2 messages);
        ``start``/``end`` bound the receive time (s, end exclusive).
        """
        for topic, t_ns, raw in self._raw(topics, start, end):
            yield topic, t_ns * 1e-9, self._decode(topic, raw, t_ns)

    def raw_messages(
        self, topics: str | Iterable[str] | None = None
    ) -> Iterator[tuple[str, int, Any]]:
        """(topic, receive time ns, serialised bytes) in receive-time order, undecoded: for
        copying a log (`codec` says how the bytes are encoded; `decode` decodes one)."""
        yield from self._raw(topics, None, None)

    def codec(self, topic: str) -> tuple[Any, str]:
        """(typestore defining the topic's type, ``ros1`` or ``cdr``) of `raw_messages`' bytes;
        `LogError` for a log that holds none (CARMEN) or a topic that is no ROS message."""
        self.topic(topic)
        return self._backend.codec(topic)

    def decode(self, topic: str, raw: Any, t_ns: int) -> Any:
        """One message of `raw_messages` as a rosbags message object."""
        return self._decode(topic, raw, t_ns)

    def _raw(
        self, topics: str | Iterable[str] | None, start: float | None, end: float | None
    ) -> Iterator[RawMessage]:
        if topics is None:
            names = [t for t in self.topics() if self._backend.decodable(t)]
        else:
            names = [topics] if isinstance(topics, str) else list(topics)
            for name in names:
                self.topic(name)
        start_ns = None if start is None else round(start * 1e9)
        stop_ns = None if end is None else round(end * 1e9)
        n = 0
        it = self._backend.raw(names, start_ns, stop_ns)
        while True:
            try:
                item = next(it)
            except StopIteration:
                return
            except LasermapError:
                raise
            except Exception as err:
                raise LogError(
                    f"{_corrupt(self.path, err)} after {n} messages of {', '.join(names)}"
                ) from err
            n += 1
            yield item

    def _decode(self, topic: str, raw: Any, t_ns: int) -> Any:
        deser = self._deser.get(topic)
        if deser is None:
            deser = self._deser[topic] = self._backend.deserializer(topic)
        try:
            return deser(raw)
        except Exception as err:
            raise LogError(
                f"{self.path.name}: cannot decode a {self.topics()[topic].msgtype} message on "
                f"{topic} at {t_ns * 1e-9:.3f} s: {err}"
            ) from err

    def _typed(self, topic: str, expected: str | Sequence[str]) -> Iterator[tuple[float, Any]]:
        self.topic(topic, expected)
        for _, t, msg in self.messages(topic):
            yield t, msg

    def scans(self, topic: str) -> Iterator[LaserScan]:
        """The ``sensor_msgs/LaserScan`` messages of ``topic`` as `LaserScan` records."""
        for _, msg in self._typed(topic, LASER_SCAN):
            yield decode_laserscan(msg)

    def point_time_format(self, topic: str, *, sample: int = 20) -> PointTimeFormat:
        """How the per-point time field of a PointCloud2 ``topic`` is read (detected once from
        the first of up to ``sample`` messages with two or more points)."""
        if topic in self._time_formats:
            return self._time_formats[topic]
        self.topic(topic, POINT_CLOUD2)
        fmt: PointTimeFormat | None = None
        for i, (_, _, msg) in enumerate(self.messages(topic)):
            layout = cloud_layout(msg)
            if layout.time_field is None:
                fmt = PointTimeFormat(None)
                break
            if int(msg.width) * int(msg.height) >= 2:
                fmt = _detect_on(msg)
                break
            if i + 1 >= sample:
                break
        fmt = fmt or PointTimeFormat(None)
        self._time_formats[topic] = fmt
        return fmt

    def slices(self, topic: str) -> Iterator[PointSlice]:
        """The ``sensor_msgs/PointCloud2`` messages of ``topic`` as `PointSlice` records."""
        fmt = self.point_time_format(topic)
        for _, msg in self._typed(topic, POINT_CLOUD2):
            yield decode_pointcloud2(msg, time_format=fmt)

    def slice_batches(self, topic: str, max_points: int = 1_000_000) -> Iterator[SliceBatch]:
        """The PointCloud2 slices of ``topic`` concatenated into `SliceBatch`es of at most
        ``max_points`` points (a single larger slice forms its own batch). Fast path for the
        unwind stage: memory stays bounded by ``max_points``."""
        fmt = self.point_time_format(topic)
        pending: list[Any] = []
        points = 0
        first = 0
        layout: Any = None
        frame = ""
        for _, msg in self._typed(topic, POINT_CLOUD2):
            n = int(msg.width) * int(msg.height)
            this_layout = cloud_layout(msg)
            this_frame = msg.header.frame_id
            if pending and (
                points + n > max_points or this_layout is not layout or this_frame != frame
            ):
                yield decode_pointcloud2_batch(pending, first, time_format=fmt)
                first += len(pending)
                pending, points = [], 0
            pending.append(msg)
            points += n
            layout, frame = this_layout, this_frame
        if pending:
            yield decode_pointcloud2_batch(pending, first, time_format=fmt)

    def joint_states(self, topic: str = "/joint_states") -> Iterator[JointStateSample]:
        """``sensor_msgs/JointState`` messages as `JointStateSample`s."""
        for _, msg in self._typed(topic, JOINT_STATE):
            yield decode_joint_state(msg)

    def odometry(self, topic: str) -> Iterator[OdometrySample]:
        """``nav_msgs/Odometry`` messages as `OdometrySample`s."""
        for _, msg in self._typed(topic, ODOMETRY):
            yield decode_odometry(msg)

    def imu(self, topic: str) -> Iterator[ImuSample]:
        """``sensor_msgs/Imu`` messages as `ImuSample`s."""
        for _, msg in self._typed(topic, IMU):
            yield decode_imu(msg)

    def transforms(self, topics: Sequence[str] = TF_TOPICS) -> Iterator[TransformSample]:
        """Every transform on the tf topics present (``/tf_static`` samples marked static)."""
        present = [t for t in topics if t in self.topics()]
        for t in present:
            self.topic(t, TF_MESSAGE)
        for topic, _, msg in self.messages(present):
            yield from decode_tf(msg, static=topic.endswith("_static"))

    def tf(self) -> TransformBuffer:
        """The log's tf tree (``/tf`` and ``/tf_static``), read once and cached."""
        if self._tf is None:
            self._tf = TransformBuffer(self.transforms())
        return self._tf

    def extrinsic(self, base_frame: str, frame: str) -> NDArray[np.float64] | None:
        """``T_base_frame`` from the log's tf: the static chain, else the transform at the log's
        start; identity when the frames are the same; None when the tree does not link them."""
        if frame == base_frame:
            return np.eye(4)
        tf = self.tf()
        if not frame or not tf.can_transform(base_frame, frame):
            return None
        return tf.lookup(base_frame, frame, None if tf.is_static(base_frame, frame) else self.start)


def _detect_on(msg: Any) -> PointTimeFormat:
    from lasermap_cli.io.messages import _column, _points, stamp_seconds

    layout = cloud_layout(msg)
    assert layout.time_field is not None
    pts = _points(msg, layout)
    return detect_point_time_format(
        _column(pts, layout.time_field), stamp_seconds(msg.header.stamp), layout.time_field
    )


def _ros2_storage(folder: Path) -> str:
    """The storage plugin named in a ROS 2 bag's metadata.yaml (``sqlite3`` or ``mcap``)."""
    import yaml

    try:
        meta = yaml.safe_load((folder / "metadata.yaml").read_text())
        return str(meta["rosbag2_bagfile_information"]["storage_identifier"])
    except Exception:  # rosbags reports a broken metadata.yaml when opening
        return "unknown"


def open_log(path: str | os.PathLike[str]) -> Log:
    """Open a ROS 1 bag, a ROS 2 bag directory, an MCAP file or a CARMEN log (see the module
    docstring)."""
    p = Path(path)
    if not p.exists():
        raise LogError(f"log not found: {p}")
    if p.is_dir():
        if (p / "metadata.yaml").is_file():
            return Log(p, _RosbagsBackend(p, f"ros2-{_ros2_storage(p)}"))
        hint = ""
        if files := sorted(p.glob("*.mcap")) + sorted(p.glob("*.bag")):
            hint = f"; open a file in it instead, e.g. {files[0]}"
        raise LogError(f"{p} is a directory but not a ROS 2 bag (no metadata.yaml){hint}")
    try:
        with open(p, "rb") as f:
            magic = f.read(13)
    except OSError as err:
        raise LogError(f"cannot open {p}: {err.strerror or err}") from err
    if magic.startswith(_MCAP_MAGIC):
        return Log(p, _McapBackend(p))
    if magic.startswith(_ROS1_MAGIC):
        if p.suffix != ".bag":
            raise LogError(f"{p} is a ROS 1 bag; rename it to end in .bag")
        return Log(p, _RosbagsBackend(p, "ros1-bag"))
    if p.suffix == ".db3":
        return Log(p, _RosbagsBackend(p, "ros2-sqlite3"))
    if not magic:
        raise LogError(f"{p} is empty")
    from lasermap_cli.io.carmen import is_carmen

    if is_carmen(p):
        return Log(p, _CarmenBackend(p))
    raise LogError(
        f"{p} is not a ROS 1 bag, a ROS 2 bag or an MCAP file, nor a CARMEN log (.log, .clf)"
    )


# ============================================================================ detection


@dataclass(frozen=True)
class DetectedTopics:
    """The sensor topics of a log: the profiler (LaserScan) and the 3D scanner, which is a
    PointCloud2 topic (``scanner_kind`` "pointcloud2") or a LaserScan on a moving frame
    (``scanner_kind`` "laserscan", the actuated 2D lidar)."""

    profiler: str | None
    scanner: str | None
    scanner_kind: str | None
    frames: dict[str, str]  # topic → frame id of its first message


def _first_frame(log: Log, topic: str) -> str:
    for _, _, msg in log.messages(topic):
        return frame_name(msg.header.frame_id)
    return ""


def detect_topics(
    log: Log,
    *,
    profiler_topic: str | None = None,
    scanner_topic: str | None = None,
    require_profiler: bool = True,
    require_scanner: bool = True,
) -> DetectedTopics:
    """Pick the profiler and scanner topics (DESIGN.md "Inputs").

    Profiler: ``profiler_topic``, else the single LaserScan topic whose frame is static in tf
    (relative to ``base_link`` when the tree has it; or the single LaserScan topic when tf does not say). Scanner: ``scanner_topic``, else the
    single PointCloud2 topic, else the single other LaserScan topic (actuated lidar). Fails with
    the candidates listed when a choice is ambiguous or a required topic is missing.
    """
    frames: dict[str, str] = {}
    scan_topics = log.topics_of_type(LASER_SCAN)
    cloud_topics = log.topics_of_type(POINT_CLOUD2)
    tf = log.tf() if any(t in log.topics() for t in TF_TOPICS) else TransformBuffer()

    def frame(topic: str) -> str:
        if topic not in frames:
            frames[topic] = _first_frame(log, topic)
        return frames[topic]

    def static(topic: str) -> bool:  # below the base, by static edges only
        return tf.is_static_frame(frame(topic), BASE_FRAME)

    def listed(topics: Sequence[str]) -> str:
        return ", ".join(f"{t} [frame {frame(t) or '?'}]" for t in topics) or "none"

    if profiler_topic is not None:
        log.topic(profiler_topic, LASER_SCAN)
        profiler: str | None = profiler_topic
    else:
        static_scans = [t for t in scan_topics if static(t)]
        if len(static_scans) == 1:
            profiler = static_scans[0]
        elif not static_scans and len(scan_topics) == 1:
            profiler = scan_topics[0]
        elif not scan_topics:
            profiler = None
            if require_profiler:
                raise LogError(
                    f"{log.path.name}: no sensor_msgs/LaserScan topic for the profiler "
                    f"(topics: {', '.join(log.topics()) or 'none'})"
                )
        else:
            candidates = static_scans or scan_topics
            raise LogError(
                f"{log.path.name}: cannot tell the profiler topic among {listed(candidates)}; "
                "pass --profiler-topic"
            )

    kind: str | None
    if scanner_topic is not None:
        info = log.topic(scanner_topic, (POINT_CLOUD2, LASER_SCAN))
        scanner: str | None = scanner_topic
        kind = "pointcloud2" if info.msgtype == POINT_CLOUD2 else "laserscan"
    elif len(cloud_topics) == 1:
        scanner, kind = cloud_topics[0], "pointcloud2"
    elif len(cloud_topics) > 1:
        raise LogError(
            f"{log.path.name}: cannot tell the scanner topic among {listed(cloud_topics)}; "
            "pass --scanner-topic"
        )
    else:
        others = [t for t in scan_topics if t != profiler]
        if len(others) == 1:
            scanner, kind = others[0], "laserscan"
        elif others:
            raise LogError(
                f"{log.path.name}: cannot tell the scanner topic among {listed(others)}; "
                "pass --scanner-topic"
            )
        else:
            scanner, kind = None, None
            if require_scanner:
                raise LogError(
                    f"{log.path.name}: no sensor_msgs/PointCloud2 topic for the scanner "
                    f"(topics: {', '.join(log.topics()) or 'none'})"
                )
    for t in (profiler, scanner):
        if t is not None:
            frame(t)
    return DetectedTopics(profiler, scanner, kind, dict(frames))
