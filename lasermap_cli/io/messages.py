"""Decoders from rosbags message objects to the records of `lasermap_cli.io.records`.

Every log format (ROS 1 bag, ROS 2 bag, MCAP) yields the same rosbags message objects
(`lasermap_cli.io.logs`), so one decoder per message type serves them all. Times are log
time in seconds, float64.

``sensor_msgs/PointCloud2`` clouds are read with one structured NumPy dtype built from the
message's ``fields``, ``point_step`` and ``is_bigendian`` (any layout, padding and datatype
INT8…FLOAT64); `decode_pointcloud2` handles one message, `decode_pointcloud2_batch` many at
once (the fast path behind `Log.slice_batches`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.errors import LogError
from lasermap_cli.io.records import (
    ImuSample,
    JointStateSample,
    LaserScan,
    OdometrySample,
    PointSlice,
    TransformSample,
)

__all__ = [
    "INTENSITY_FIELDS",
    "RING_FIELDS",
    "TIME_FIELDS",
    "CloudLayout",
    "PointTimeFormat",
    "SliceBatch",
    "cloud_layout",
    "decode_imu",
    "decode_joint_state",
    "decode_laserscan",
    "decode_odometry",
    "decode_pointcloud2",
    "decode_pointcloud2_batch",
    "decode_tf",
    "detect_point_time_format",
    "frame_name",
    "stamp_seconds",
]

# Per-point time field spellings, most specific first: Ouster `t` (uint32 ns relative),
# Velodyne `time` (float32 s relative), Hesai `timestamp` (float64 s absolute; some drivers ns),
# Livox `offset_time` (uint32 ns relative), others `time_stamp`, `time_offset`, `ts`.
TIME_FIELDS: tuple[str, ...] = (
    "t",
    "time",
    "timestamp",
    "offset_time",
    "time_stamp",
    "time_offset",
    "ts",
)
INTENSITY_FIELDS: tuple[str, ...] = ("intensity", "intensities", "i", "reflectivity")
RING_FIELDS: tuple[str, ...] = ("ring", "channel", "line", "laser_id")

# sensor_msgs/PointField datatype → NumPy kind+size (byte order added per message).
_POINTFIELD_TYPES: dict[int, str] = {
    1: "i1",
    2: "u1",
    3: "i2",
    4: "u2",
    5: "i4",
    6: "u4",
    7: "f4",
    8: "f8",
}

# Unit rule thresholds, see `detect_point_time_format`.
_NS_SPAN = 100.0
_NS_MAGNITUDE = 1e12
_RELATIVE_LIMIT_S = 1.0


def stamp_seconds(stamp: Any) -> float:
    """A ``builtin_interfaces/Time`` (ROS 1 ``time`` as rosbags gives it) in seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def frame_name(frame_id: str) -> str:
    """A frame id without the ROS 1 leading slash (``/base_link`` → ``base_link``)."""
    return frame_id[1:] if frame_id.startswith("/") else frame_id


def decode_laserscan(msg: Any) -> LaserScan:
    """``sensor_msgs/LaserScan`` → `LaserScan` (ranges/intensities as float32 copies); a
    clockwise scan (negative ``angle_increment``) is turned around (`LaserScan.counter_clockwise`).
    `LogError` when the beam geometry (``angle_min``, ``angle_increment``, ``time_increment``)
    is not finite: no beam would have a direction or a time."""
    geometry = (float(msg.angle_min), float(msg.angle_increment), float(msg.time_increment))
    if not all(math.isfinite(v) for v in geometry):
        raise LogError(
            f"LaserScan in frame {frame_name(msg.header.frame_id)!r} at "
            f"{stamp_seconds(msg.header.stamp):.3f} s: angle_min {geometry[0]:g}, angle_increment "
            f"{geometry[1]:g}, time_increment {geometry[2]:g} are not a beam geometry"
        )
    return LaserScan(
        stamp=stamp_seconds(msg.header.stamp),
        frame_id=frame_name(msg.header.frame_id),
        angle_min=float(msg.angle_min),
        angle_increment=float(msg.angle_increment),
        time_increment=float(msg.time_increment),
        scan_time=float(msg.scan_time),
        range_min=float(msg.range_min),
        range_max=float(msg.range_max),
        ranges=np.array(msg.ranges, dtype=np.float32),
        intensities=np.array(msg.intensities, dtype=np.float32),
    ).counter_clockwise()


def decode_joint_state(msg: Any) -> JointStateSample:
    """``sensor_msgs/JointState`` → `JointStateSample`; missing velocities are NaN."""
    names = tuple(str(n) for n in msg.name)
    positions = np.array(msg.position, dtype=np.float64)
    velocities = np.array(msg.velocity, dtype=np.float64)
    if len(velocities) != len(names):
        velocities = np.full(len(names), np.nan)
    if len(positions) != len(names):
        positions = np.full(len(names), np.nan)
    return JointStateSample(
        stamp=stamp_seconds(msg.header.stamp),
        names=names,
        positions=positions,
        velocities=velocities,
    )


def decode_tf(msg: Any, *, static: bool) -> list[TransformSample]:
    """``tf2_msgs/TFMessage`` → one `TransformSample` (``T_parent_child``) per transform."""
    out = []
    for ts in msg.transforms:
        tr = ts.transform.translation
        q = ts.transform.rotation
        out.append(
            TransformSample(
                stamp=stamp_seconds(ts.header.stamp),
                parent=frame_name(ts.header.frame_id),
                child=frame_name(ts.child_frame_id),
                translation=np.array([tr.x, tr.y, tr.z], dtype=np.float64),
                rotation_xyzw=np.array([q.x, q.y, q.z, q.w], dtype=np.float64),
                static=static,
            )
        )
    return out


def decode_odometry(msg: Any) -> OdometrySample:
    """``nav_msgs/Odometry`` → `OdometrySample` (pose part; covariance 6×6 row-major)."""
    p = msg.pose.pose.position
    q = msg.pose.pose.orientation
    return OdometrySample(
        stamp=stamp_seconds(msg.header.stamp),
        frame_id=frame_name(msg.header.frame_id),
        child_frame=frame_name(msg.child_frame_id),
        translation=np.array([p.x, p.y, p.z], dtype=np.float64),
        rotation_xyzw=np.array([q.x, q.y, q.z, q.w], dtype=np.float64),
        covariance=np.array(msg.pose.covariance, dtype=np.float64).reshape(6, 6),
    )


def decode_imu(msg: Any) -> ImuSample:
    """``sensor_msgs/Imu`` → `ImuSample`."""
    q = msg.orientation
    w = msg.angular_velocity
    a = msg.linear_acceleration
    return ImuSample(
        stamp=stamp_seconds(msg.header.stamp),
        frame_id=frame_name(msg.header.frame_id),
        orientation_xyzw=np.array([q.x, q.y, q.z, q.w], dtype=np.float64),
        angular_velocity=np.array([w.x, w.y, w.z], dtype=np.float64),
        linear_acceleration=np.array([a.x, a.y, a.z], dtype=np.float64),
    )


# --------------------------------------------------------------------------- PointCloud2


@dataclass(frozen=True)
class CloudLayout:
    """How to read one PointCloud2 layout: a structured dtype over ``point_step`` bytes holding
    the fields lasermap uses, and which field plays which role (None when absent)."""

    dtype: np.dtype[Any]
    time_field: str | None
    intensity_field: str | None
    ring_field: str | None
    field_names: tuple[str, ...]


@dataclass(frozen=True)
class PointTimeFormat:
    """How a cloud's per-point time field maps to absolute seconds:
    ``t = (stamp if relative else 0) + scale · value``. ``field`` None: no time field
    (every point gets the header stamp)."""

    field: str | None
    relative: bool = True
    scale: float = 1.0

    @property
    def description(self) -> str:
        if self.field is None:
            return "none (header stamp)"
        unit = "ns" if self.scale != 1.0 else "s"
        return f"{'relative' if self.relative else 'absolute'} {unit}"


NO_TIME = PointTimeFormat(None)


@dataclass(frozen=True)
class SliceBatch:
    """Many consecutive PointCloud2 slices of one topic, concatenated.

    xyz (N, 3) float64 in the slices' frame; intensity (N,) float32; time (N,) float64
    absolute s; slice_index (N,) int64 index of the point's message in the topic (0-based,
    counting every message of the topic); ring (N,) int32; slice_stamps (S,) header stamps of
    the S slices in the batch whose indices are ``first_slice … first_slice + S - 1``.
    """

    frame_id: str
    xyz: NDArray[np.float64]
    intensity: NDArray[np.float32]
    time: NDArray[np.float64]
    slice_index: NDArray[np.int64]
    ring: NDArray[np.int32]
    slice_stamps: NDArray[np.float64]
    first_slice: int

    def __len__(self) -> int:
        return len(self.xyz)


def _pick(names: Sequence[str], candidates: Sequence[str]) -> str | None:
    lowered = {n.lower(): n for n in names}
    for c in candidates:
        if c in lowered:
            return lowered[c]
    return None


@functools.lru_cache(maxsize=64)
def _layout(
    fields: tuple[tuple[str, int, int, int], ...], point_step: int, bigendian: bool
) -> CloudLayout:
    names = tuple(f[0] for f in fields)
    by_name = {f[0]: f for f in fields}
    missing = [a for a in ("x", "y", "z") if a not in by_name]
    if missing:
        raise LogError(
            f"PointCloud2 without {'/'.join(missing)} field(s) (fields: {', '.join(names) or 'none'})"
        )
    time_field = _pick(names, TIME_FIELDS)
    intensity_field = _pick(names, INTENSITY_FIELDS)
    ring_field = _pick(names, RING_FIELDS)
    order = ">" if bigendian else "<"
    dt_names, dt_formats, dt_offsets = [], [], []
    for name in ("x", "y", "z", intensity_field, time_field, ring_field):
        if name is None or name in dt_names:
            continue
        _, offset, datatype, _count = by_name[name]
        kind = _POINTFIELD_TYPES.get(datatype)
        if kind is None:
            raise LogError(f"PointCloud2 field {name!r} has unknown datatype {datatype}")
        size = int(kind[1:])
        if offset + size > point_step:
            raise LogError(
                f"PointCloud2 field {name!r} (offset {offset}) does not fit point_step {point_step}"
            )
        dt_names.append(name)
        # count > 1: only the first element is used (read as a scalar at the field's offset,
        # so a count that does not fit the point, up to 2^32 - 1, is no concern here)
        dt_formats.append(np.dtype(order + kind))
        dt_offsets.append(offset)
    try:
        dtype = np.dtype(
            {
                "names": dt_names,
                "formats": dt_formats,
                "offsets": dt_offsets,
                "itemsize": point_step,
            }
        )
    except ValueError as err:  # NumPy's limits, e.g. a point_step of 2^31 or more
        raise LogError(f"PointCloud2 point_step {point_step} cannot be read ({err})") from err
    return CloudLayout(dtype, time_field, intensity_field, ring_field, names)


def cloud_layout(msg: Any) -> CloudLayout:
    """The (cached) `CloudLayout` of a ``sensor_msgs/PointCloud2`` message."""
    # rosbags gives str/int already; the tuple is only the cache key
    fields = tuple([(f.name, f.offset, f.datatype, f.count) for f in msg.fields])
    return _layout(fields, int(msg.point_step), bool(msg.is_bigendian))


def _point_bytes(msg: Any) -> NDArray[np.uint8]:
    """The message's point bytes, ``width · height · point_step`` of them, rows packed
    (a view of the message data unless ``row_step`` pads the rows)."""
    n = int(msg.width) * int(msg.height)
    step = int(msg.point_step)
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    row = int(msg.width) * step
    height, row_step = int(msg.height), int(msg.row_step)
    if n and row_step != row and height > 1:
        need = row_step * (height - 1) + row
        if row_step < row or data.size < need:
            raise LogError(
                f"PointCloud2 data has {data.size} bytes, row_step {row_step} × {height} rows needs {need}"
            )
        data = np.ascontiguousarray(data)
        rows = np.lib.stride_tricks.as_strided(data, shape=(height, row), strides=(row_step, 1))
        return np.ascontiguousarray(rows).reshape(-1)
    if data.size < n * step:
        raise LogError(f"PointCloud2 data has {data.size} bytes, {n} points need {n * step}")
    return data[: n * step]


def _points(msg: Any, layout: CloudLayout) -> NDArray[Any]:
    """The structured point array of a message (a view when the rows are packed)."""
    data = _point_bytes(msg)
    if data.size == 0:
        return np.zeros(0, layout.dtype)
    return np.frombuffer(np.ascontiguousarray(data), dtype=layout.dtype)


def _xyz(pts: NDArray[Any], layout: CloudLayout) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """(N, 3) float64 coordinates and the mask of finite points.

    Column by column on 1-D strided views: several times faster than casting an (N, 3)
    strided view or reducing ``isfinite`` over axis 1.
    """
    n = len(pts)
    xyz = np.empty((n, 3), dtype=np.float64)
    finite = np.ones(n, dtype=bool)
    for i, axis in enumerate("xyz"):
        col = _column(pts, axis)
        xyz[:, i] = col
        if col.dtype.kind == "f":
            finite &= np.isfinite(col)
    return xyz, finite


def _column(points: NDArray[Any], name: str) -> NDArray[Any]:
    col = points[name]
    return col[:, 0] if col.ndim > 1 else col


def _as_int32(col: NDArray[Any]) -> NDArray[np.int32]:
    """A ring column as int32: a float ring's non-finite values become -1, values beyond the
    int32 range are clipped (a plain cast of NaN is undefined and warns)."""
    if col.dtype.kind == "f":
        col = np.nan_to_num(col.astype(np.float64), nan=-1.0, posinf=2**31 - 1, neginf=-(2**31))
        col = np.clip(col, -(2**31), 2**31 - 1)
    elif col.dtype != np.int32 and col.dtype.itemsize >= 4:  # uint32, (u)int64
        col = np.clip(col, -(2**31), 2**31 - 1)
    return col.astype(np.int32)


def _as_float32(col: NDArray[Any]) -> NDArray[np.float32]:
    """An intensity column as float32 (a float64 beyond the float32 range becomes ±inf)."""
    with np.errstate(over="ignore"):
        return col.astype(np.float32)


def detect_point_time_format(
    values: NDArray[Any], stamp: float, field: str | None
) -> PointTimeFormat:
    """Detect how per-point times ``values`` (one cloud's raw time field) relate to its stamp.

    Rule (by magnitude, documented for users in ``lasermap info``):

    1. Unit. If the values span more than 100 within the cloud they are nanoseconds (a slice
       lasts far less than 100 s, and far more than 100 ns). With a smaller span (one point,
       equal times): integer fields are nanoseconds (Ouster ``t``, Livox ``offset_time``),
       float fields are nanoseconds only beyond 1e12 (absolute ns), else seconds.
    2. Relative or absolute. With ``u`` the median in seconds: absolute when ``|u| ≥ 1 s`` and
       ``u`` lies closer to the header stamp than to zero (``|u - stamp| < |u|``); relative
       offsets (positive or negative, e.g. Velodyne stamps at the end of a sweep) are below
       one second. Output times are ``stamp + u`` (relative) or ``u`` (absolute), float64.
    """
    if field is None or values.size == 0:
        return PointTimeFormat(field)
    v = values.astype(np.float64, copy=False)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return PointTimeFormat(field)
    span = float(v.max() - v.min())
    magnitude = float(np.abs(v).max())
    if span > _NS_SPAN or np.issubdtype(values.dtype, np.integer):
        scale = 1e-9
    else:
        scale = 1e-9 if magnitude > _NS_MAGNITUDE else 1.0
    u = float(np.median(v)) * scale
    absolute = abs(u) >= _RELATIVE_LIMIT_S and abs(u - stamp) < abs(u)
    return PointTimeFormat(field, relative=not absolute, scale=scale)


def _times(
    raw: NDArray[Any], fmt: PointTimeFormat, base: float | NDArray[np.float64]
) -> NDArray[np.float64]:
    """Absolute float64 seconds; ``base`` is the stamp (scalar or per point)."""
    t = raw.astype(np.float64)  # float64 BEFORE adding the stamp (NumPy 2 weak promotion)
    if fmt.scale != 1.0:
        t *= fmt.scale
    if fmt.relative:
        t += base
    return t


def decode_pointcloud2(msg: Any, *, time_format: PointTimeFormat | None = None) -> PointSlice:
    """``sensor_msgs/PointCloud2`` → `PointSlice`, non-finite points dropped.

    ``time_format`` fixes how the per-point time field is read (a `Log` detects it once per
    topic); when None it is detected on this message (`detect_point_time_format`).
    """
    layout = cloud_layout(msg)
    stamp = stamp_seconds(msg.header.stamp)
    pts = _points(msg, layout)
    n = len(pts)
    xyz, keep = _xyz(pts, layout)
    raw_t = _column(pts, layout.time_field) if layout.time_field else None
    if raw_t is not None:
        fmt = time_format if time_format is not None and time_format.field else None
        fmt = fmt or detect_point_time_format(raw_t, stamp, layout.time_field)
        time = _times(raw_t, fmt, stamp)
    else:
        time = np.full(n, stamp, dtype=np.float64)
    intensity = (
        _as_float32(_column(pts, layout.intensity_field))
        if layout.intensity_field
        else np.zeros(n, np.float32)
    )
    ring = (
        _as_int32(_column(pts, layout.ring_field))
        if layout.ring_field
        else np.arange(n, dtype=np.int32)
    )
    keep &= np.isfinite(time)
    if not keep.all():
        xyz, intensity, time, ring = xyz[keep], intensity[keep], time[keep], ring[keep]
    return PointSlice(
        stamp=stamp,
        frame_id=frame_name(msg.header.frame_id),
        xyz=xyz,
        intensity=np.ascontiguousarray(intensity),
        time=time,
        ring=np.ascontiguousarray(ring),
    )


_GROUP_POINTS = 1 << 16  # points decoded together inside a batch: keeps temporaries in cache


def decode_pointcloud2_batch(
    msgs: Sequence[Any], first_slice: int, *, time_format: PointTimeFormat | None = None
) -> SliceBatch:
    """Decode consecutive PointCloud2 messages of one layout into one `SliceBatch`.

    The outputs are allocated once; groups of messages (about 65 k points) are concatenated
    and read with one structured dtype, each field written straight into its slice of the
    outputs, so the per-point work is a handful of vectorised NumPy operations whose
    temporaries stay in cache.
    """
    if not msgs:
        raise ValueError("decode_pointcloud2_batch needs at least one message")
    layout = cloud_layout(msgs[0])
    step = layout.dtype.itemsize
    chunks = [_point_bytes(m) for m in msgs]
    counts = np.array([c.size // step for c in chunks], dtype=np.int64)
    stamps = np.array([stamp_seconds(m.header.stamp) for m in msgs], dtype=np.float64)
    n = int(counts.sum())
    fmt = time_format if time_format is not None and time_format.field else None
    if layout.time_field and fmt is None:
        k = int(np.argmax(counts))
        sample = np.frombuffer(np.ascontiguousarray(chunks[k]), dtype=layout.dtype)
        fmt = detect_point_time_format(
            _column(sample, layout.time_field), float(stamps[k]), layout.time_field
        )
    xyz = np.empty((n, 3), dtype=np.float64)
    intensity = np.zeros(n, dtype=np.float32)
    time = np.empty(n, dtype=np.float64)
    ring = np.empty(n, dtype=np.int32)
    keep = np.empty(n, dtype=bool)
    index = np.repeat(np.arange(first_slice, first_slice + len(msgs), dtype=np.int64), counts)
    ends = np.cumsum(counts)
    i = 0
    while i < len(msgs):
        # messages i..j-1 form one group of at most _GROUP_POINTS points (at least one message)
        lo = int(ends[i] - counts[i])
        j = max(i + 1, int(np.searchsorted(ends, lo + _GROUP_POINTS, side="right")))
        hi = int(ends[j - 1])
        if hi > lo:
            data = np.concatenate(chunks[i:j]) if j - i > 1 else np.ascontiguousarray(chunks[i])
            pts = np.frombuffer(data, dtype=layout.dtype)
            for a, axis in enumerate("xyz"):
                col = _column(pts, axis)
                xyz[lo:hi, a] = col
                finite = np.isfinite(col) if col.dtype.kind == "f" else np.ones(hi - lo, bool)
                if a == 0:
                    keep[lo:hi] = finite
                else:
                    keep[lo:hi] &= finite
            group_counts = counts[i:j]
            if layout.time_field and fmt is not None:
                t = time[lo:hi]
                t[:] = _column(pts, layout.time_field)  # cast to float64 first (weak promotion)
                if fmt.scale != 1.0:
                    t *= fmt.scale
                if fmt.relative:
                    t += np.repeat(stamps[i:j], group_counts)
                keep[lo:hi] &= np.isfinite(t)
            else:
                time[lo:hi] = np.repeat(stamps[i:j], group_counts)
            if layout.intensity_field:
                with np.errstate(over="ignore"):  # beyond float32: ±inf, as `_as_float32`
                    intensity[lo:hi] = _column(pts, layout.intensity_field)
            if layout.ring_field:
                ring[lo:hi] = _as_int32(_column(pts, layout.ring_field))
            else:
                starts = np.repeat(ends[i:j] - group_counts - lo, group_counts)
                ring[lo:hi] = np.arange(hi - lo, dtype=np.int64) - starts
        i = j
    if not keep.all():
        xyz, intensity, time, ring, index = (
            xyz[keep],
            intensity[keep],
            time[keep],
            ring[keep],
            index[keep],
        )
    return SliceBatch(
        frame_id=frame_name(msgs[0].header.frame_id),
        xyz=xyz,
        intensity=intensity,
        time=time,
        slice_index=index,
        ring=ring,
        slice_stamps=stamps,
        first_slice=first_slice,
    )
