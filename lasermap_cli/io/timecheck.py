"""Time checks on a log: header stamps against receive times, order, gaps, per-point times.

`check_times` streams the log once (headers only are used; per-point time fields of
PointCloud2 topics are examined on an evenly spread sample of messages) and returns a
`TimeReport` whose ``findings`` say in plain words what is wrong, e.g. a sensor on its own
clock (header stamps years away from the receive times), stamps out of order or duplicated,
gaps and clock jumps longer than 5× the median period.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lasermap_cli.io.logs import POINT_CLOUD2, TF_MESSAGE, Log
from lasermap_cli.io.messages import (
    _column,
    _points,
    cloud_layout,
    detect_point_time_format,
    frame_name,
    stamp_seconds,
)

__all__ = [
    "GAP_FACTOR",
    "OFFSET_WARN_S",
    "PointTimeReport",
    "TimeReport",
    "TopicTiming",
    "as_dict",
    "check_times",
    "human_duration",
]

logger = logging.getLogger(__name__)

GAP_FACTOR = 5.0  # a gap/jump is longer than this many median periods
OFFSET_WARN_S = 1.0  # |header stamp - receive time| beyond this: the sensor has its own clock
_MIN_JUMP_S = 0.1


def human_duration(seconds: float) -> str:
    """``3.2 years``, ``2.0 days``, ``5.0 h``, ``12.3 min``, ``4.20 s``, ``35.0 ms``."""
    s = abs(seconds)
    for unit, size in (("years", 365.25 * 86400), ("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if s >= size:
            return f"{s / size:.1f} {unit}"
    if s >= 1.0:
        return f"{s:.2f} s"
    if s >= 1e-3:
        return f"{s * 1e3:.1f} ms"
    return f"{s * 1e6:.0f} µs"


@dataclass
class PointTimeReport:
    """Per-point time field of a PointCloud2 topic over the sampled messages.

    ``offset_min``/``offset_max``: earliest/latest point time relative to its header stamp (s);
    ``span_max``: longest point-time span within one message (s).
    """

    field: str | None
    format: str
    relative: bool
    unit: str
    sampled: int
    offset_min: float
    offset_max: float
    span_max: float
    formats_seen: list[str]


@dataclass
class TopicTiming:
    """Timing figures of one topic (receive times and, when present, header stamps), seconds."""

    topic: str
    msgtype: str
    count: int
    first: float
    last: float
    rate_hz: float
    frames: list[str]
    has_stamps: bool = False
    stamp_first: float | None = None
    stamp_last: float | None = None
    stamp_offset: float | None = None  # median(header stamp - receive time)
    median_period: float | None = None
    unsorted: int = 0
    duplicates: int = 0
    gaps: int = 0
    max_gap: float = 0.0
    max_gap_at: float | None = None
    jumps: int = 0
    max_jump: float = 0.0
    points: PointTimeReport | None = None
    findings: list[str] = field(default_factory=list)


@dataclass
class TimeReport:
    """The result of `check_times`: per-topic figures and the findings of all topics."""

    start: float
    end: float
    topics: dict[str, TopicTiming]

    @property
    def findings(self) -> list[str]:
        return [f for t in self.topics.values() for f in t.findings]


@dataclass
class _Acc:
    recv: list[float] = field(default_factory=list)
    stamps: list[float] = field(default_factory=list)
    stamp_recv: list[float] = field(default_factory=list)
    frames: dict[str, int] = field(default_factory=dict)
    point_formats: list[str] = field(default_factory=list)
    offsets: list[tuple[float, float]] = field(default_factory=list)
    fields: list[str | None] = field(default_factory=list)
    relative: list[bool] = field(default_factory=list)
    scales: list[float] = field(default_factory=list)


def _header_of(msg: Any, msgtype: str) -> tuple[float, str] | None:
    if msgtype == TF_MESSAGE:
        transforms = msg.transforms
        if len(transforms) == 0:
            return None
        h = transforms[0].header
        return stamp_seconds(h.stamp), frame_name(h.frame_id)
    header = getattr(msg, "header", None)
    if header is None or not hasattr(header, "stamp"):
        return None
    return stamp_seconds(header.stamp), frame_name(header.frame_id)


def _sample_points(acc: _Acc, msg: Any) -> None:
    layout = cloud_layout(msg)
    stamp = stamp_seconds(msg.header.stamp)
    acc.fields.append(layout.time_field)
    if layout.time_field is None:
        acc.point_formats.append("none (header stamp)")
        return
    pts = _points(msg, layout)
    if len(pts) == 0:
        return
    raw = _column(pts, layout.time_field)
    fmt = detect_point_time_format(raw, stamp, layout.time_field)
    acc.point_formats.append(fmt.description)
    acc.relative.append(fmt.relative)
    acc.scales.append(fmt.scale)
    t = raw.astype(np.float64) * fmt.scale
    t = t[np.isfinite(t)]
    if t.size:
        rel = t if fmt.relative else t - stamp
        acc.offsets.append((float(rel.min()), float(rel.max())))


def check_times(
    log: Log, *, point_sample: int = 20, progress: Callable[[int], None] | None = None
) -> TimeReport:
    """Stream ``log`` once and check its times (see the module docstring).

    ``point_sample``: PointCloud2 messages per topic whose per-point times are examined.
    ``progress`` is called with the number of messages read since the last call.
    """
    topics = log.topics()
    accs = {name: _Acc() for name in topics}
    sample_at: dict[str, set[int]] = {}
    for name, info in topics.items():
        if info.msgtype == POINT_CLOUD2 and info.count:
            k = min(point_sample, info.count)
            sample_at[name] = set(np.linspace(0, info.count - 1, k).round().astype(int).tolist())
    index = dict.fromkeys(topics, 0)
    done = 0
    for topic, recv, msg in log.messages():
        acc = accs[topic]
        acc.recv.append(recv)
        hdr = _header_of(msg, topics[topic].msgtype)
        if hdr is not None:
            acc.stamps.append(hdr[0])
            acc.stamp_recv.append(recv)
            acc.frames[hdr[1]] = acc.frames.get(hdr[1], 0) + 1
        if topic in sample_at and index[topic] in sample_at[topic]:
            _sample_points(acc, msg)
        index[topic] += 1
        done += 1
        if progress is not None and done % 1000 == 0:
            progress(1000)
    if progress is not None and done % 1000:
        progress(done % 1000)
    out = {name: _summarise(name, topics[name].msgtype, accs[name]) for name in topics}
    return TimeReport(log.start, log.end, out)


def _summarise(name: str, msgtype: str, acc: _Acc) -> TopicTiming:
    recv = np.asarray(acc.recv, dtype=np.float64)
    n = len(recv)
    first = float(recv[0]) if n else 0.0
    last = float(recv[-1]) if n else 0.0
    rate = (n - 1) / (last - first) if n > 1 and last > first else 0.0
    frames = sorted((f for f in acc.frames if f), key=lambda f: -acc.frames[f])
    tt = TopicTiming(name, msgtype, n, first, last, rate, frames)
    static_topic = name.endswith("_static")
    # receive-time gaps
    if n > 2 and not static_topic:
        d = np.diff(recv)
        period = float(np.median(d))
        tt.median_period = period
        if period > 0:
            big = d > GAP_FACTOR * period
            tt.gaps = int(big.sum())
            if tt.gaps:
                i = int(np.argmax(d))
                tt.max_gap, tt.max_gap_at = float(d[i]), float(recv[i])
                tt.findings.append(
                    f"{name}: {tt.gaps} gap(s) longer than {GAP_FACTOR:g}× the median period "
                    f"({human_duration(period)}); longest {human_duration(tt.max_gap)} at "
                    f"{tt.max_gap_at - first:.2f} s into the topic"
                )
    stamps = np.asarray(acc.stamps, dtype=np.float64)
    if len(stamps) and (msgtype != TF_MESSAGE or not static_topic):
        srecv = np.asarray(acc.stamp_recv, dtype=np.float64)
        tt.has_stamps = True
        tt.stamp_first, tt.stamp_last = float(stamps.min()), float(stamps.max())
        offset = float(np.median(stamps - srecv))
        tt.stamp_offset = offset
        if abs(offset) > OFFSET_WARN_S:
            side = "behind" if offset < 0 else "ahead of"
            tt.findings.append(
                f"{name}: header stamps are {human_duration(offset)} ({abs(offset):.3f} s) {side} "
                "the log's receive times: the sensor runs on its own clock"
            )
        if len(stamps) > 1 and not static_topic:
            ds = np.diff(stamps)
            tt.unsorted = int((ds < 0).sum())
            tt.duplicates = int((ds == 0).sum())
            if tt.unsorted:
                tt.findings.append(f"{name}: {tt.unsorted} header stamp(s) go backwards")
            if tt.duplicates:
                tt.findings.append(f"{name}: {tt.duplicates} duplicated header stamp(s)")
            dr = np.diff(srecv)
            period = float(np.median(ds)) if len(ds) else 0.0
            if period > 0:
                limit = max(GAP_FACTOR * period, _MIN_JUMP_S)
                dev = np.abs(ds - dr)
                tt.jumps = int((dev > limit).sum())
                if tt.jumps:
                    tt.max_jump = float(dev.max())
                    tt.findings.append(
                        f"{name}: the header clock jumps {tt.jumps} time(s) against the receive "
                        f"times (largest {human_duration(tt.max_jump)})"
                    )
    if acc.fields:
        tt.points = _points_report(name, acc, tt)
    return tt


def _points_report(name: str, acc: _Acc, tt: TopicTiming) -> PointTimeReport:
    fields = sorted({f for f in acc.fields if f is not None})
    formats = sorted(set(acc.point_formats))
    if not fields:
        tt.findings.append(f"{name}: no per-point time field; every point gets its header stamp")
        return PointTimeReport(
            None, "none (header stamp)", True, "", len(acc.fields), 0.0, 0.0, 0.0, formats
        )
    offsets = np.asarray(acc.offsets) if acc.offsets else np.zeros((1, 2))
    relative = all(acc.relative) if acc.relative else True
    unit = "ns" if acc.scales and acc.scales[0] != 1.0 else "s"
    report = PointTimeReport(
        field=fields[0],
        format=formats[0] if len(formats) == 1 else "inconsistent",
        relative=relative,
        unit=unit,
        sampled=len(acc.fields),
        offset_min=float(offsets[:, 0].min()),
        offset_max=float(offsets[:, 1].max()),
        span_max=float((offsets[:, 1] - offsets[:, 0]).max()),
        formats_seen=formats,
    )
    if len(formats) > 1:
        tt.findings.append(
            f"{name}: per-point time field {fields[0]!r} reads differently across messages "
            f"({', '.join(formats)}); pass the unit explicitly"
        )
    if max(abs(report.offset_min), abs(report.offset_max)) > OFFSET_WARN_S:
        tt.findings.append(
            f"{name}: per-point times lie up to {human_duration(max(abs(report.offset_min), abs(report.offset_max)))} "
            "from their header stamps"
        )
    return report


def as_dict(report: TimeReport) -> dict[str, Any]:
    """JSON-ready form of a `TimeReport` (stable keys)."""
    from dataclasses import asdict

    return {
        "start": report.start,
        "end": report.end,
        "topics": {name: asdict(t) for name, t in report.topics.items()},
        "findings": report.findings,
    }
