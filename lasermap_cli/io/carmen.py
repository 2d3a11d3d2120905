"""CARMEN logs (``.log``/``.clf``, plain or gzip): laser scans, odometry, reference poses.

The text format of the CARMEN toolkit (Montemerlo et al. 2003) and of the Radish / Freiburg
benchmark logs: one message per line, ``KEYWORD fields… timestamp host logger_timestamp``.
Read here:

- ``FLASER``/``RLASER`` (front/rear laser, old format):
  ``n r1 … rn x y θ odom_x odom_y odom_θ``. The format carries no beam geometry: the field of
  view is 180° from −90° (counter-clockwise, beam 0 on the right), 1° per beam for 180 or 181
  readings, 0.5° for 360 or 361, else 180° over n − 1 intervals — unless the log's PARAM lines
  ``laser_{front,rear}_laser_fov`` / ``…_resolution`` (degrees) say otherwise.
- ``ROBOTLASER1``/``ROBOTLASER2`` and ``RAWLASER1``…``RAWLASER4``: ``laser_type start_angle
  field_of_view angular_resolution maximum_range accuracy remission_mode n r1 … rn
  [m e1 … em]``, angles in radians; ROBOTLASER then has the laser's and the robot's pose.
- ``ODOM x y θ tv rv accel``.

Laser *k* (1 front, 2 rear, 3, 4) becomes the topic `LASER_TOPICS` [k] in frame
`LASER_FRAMES` [k]; when a log holds several message kinds for one laser (a ROBOTLASER1 and a
RAWLASER1 per scan), the first of ROBOTLASER, FLASER/RLASER, RAWLASER is kept.

No-returns: a laser reports "nothing within range" as its maximum reading (81.91 m for a SICK
LMS in cm mode, 50 m in some logs). The largest reading of a laser's log counts as that value
when it repeats (at least `_MAX_READING_REPEATS` times and 0.1 % of the readings: a real return
at the very maximum does not); those readings become +inf and the scans' ``range_max`` that
value. Zero readings stay as they are and fall below ``range_min``.

Stamps: the ``timestamp`` field is the scan's stamp, ``logger_timestamp`` its receive time.
The file order is the order of the measurements; a stamp that does not increase is replaced by
the one interpolated between its increasing neighbours, with one warning per log saying how
many were repaired.

The pose fields of the laser messages are kept as `CarmenLaser.reference` (for a "corrected"
log they are the reference trajectory of the laser) and are never part of a scan. ODOM lines
are offered as odometry (`ODOMETRY_TOPIC`) when they agree with the odometry the laser messages
carry (the ``odom_*`` / robot pose fields; relative motion between consecutive scans), or when
the lasers carry none (RAWLASER). In a corrected log those fields equal the poses: the ODOM
lines cannot be checked against the lasers' clock without the reference, and are not offered.
"""

from __future__ import annotations

import gzip
import logging
import math
import os
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.errors import LogError
from lasermap_cli.io.records import LaserScan, OdometrySample

__all__ = [
    "LASER_FRAMES",
    "LASER_TOPICS",
    "ODOMETRY_TOPIC",
    "CarmenLaser",
    "CarmenLog",
    "is_carmen",
    "read_carmen",
]

logger = logging.getLogger(__name__)

F64 = NDArray[np.float64]

LASER_TOPICS = {1: "/scan", 2: "/scan_rear", 3: "/scan3", 4: "/scan4"}
LASER_FRAMES = {1: "laser", 2: "laser_rear", 3: "laser3", 4: "laser4"}
ODOMETRY_TOPIC = "/odom"
SUFFIXES = (".log", ".clf", ".log.gz", ".clf.gz")
# message kind → (laser id, preference: lower is kept when a laser has several kinds)
_LASERS = {
    "ROBOTLASER1": (1, 0),
    "ROBOTLASER2": (2, 0),
    "FLASER": (1, 1),
    "RLASER": (2, 1),
    "RAWLASER1": (1, 2),
    "RAWLASER2": (2, 2),
    "RAWLASER3": (3, 2),
    "RAWLASER4": (4, 2),
}
_KEYWORDS = {*_LASERS, "ODOM", "PARAM", "SYNC", "TRUEPOS", "NEFF", "RAWLASER", "ROBOTLASER"}
_MAX_READING_REPEATS = 10
_RANGE_MIN = 1e-3  # m: zero readings (no measurement in some loggers) are not returns
# ODOM agrees with the lasers' own odometry when the median difference of the relative motion
# between consecutive scans is below this plus a tenth of the median step
_ODOMETRY_AGREEMENT_M = 0.02


@dataclass(frozen=True)
class CarmenLaser:
    """One laser of a CARMEN log: its scans (time-ordered), their receive times (s) and the
    pose fields of its messages — (N, 3) x, y, yaw of the laser, or None for RAWLASER."""

    topic: str
    frame: str
    kind: str
    scans: list[LaserScan]
    receive: F64
    reference: F64 | None


@dataclass(frozen=True)
class CarmenLog:
    """The readable content of a CARMEN log (see the module docstring)."""

    path: Path
    lasers: dict[str, CarmenLaser]  # topic → laser
    odometry: list[OdometrySample]  # empty when the log has no usable ODOM lines
    odometry_receive: F64
    params: dict[str, str]
    repaired_stamps: int
    ignored: dict[str, int] = field(default_factory=dict)  # lines of other kinds, per keyword


@dataclass
class _Reading:
    laser: int
    kind: str
    stamp: float
    receive: float
    angle_min: float | None  # None: FLASER/RLASER (geometry from the count)
    angle_increment: float | None
    maximum_range: float  # inf when the message does not say
    ranges: F64
    remissions: F64
    pose: F64 | None  # laser pose fields
    odometry: F64 | None  # the odometry the message carries (odom_*, robot pose)


# what reading a damaged (gzip) text file raises; zlib.error: corrupt deflate data
_UNREADABLE = (OSError, EOFError, UnicodeDecodeError, gzip.BadGzipFile, zlib.error)
# |stamp| limit (s): a time in int64 nanoseconds, as the logs' receive times are kept
_TIME_LIMIT_S = 9.2e9


def _time(word: str) -> float:
    """A timestamp field: a finite number of seconds that int64 nanoseconds can hold."""
    t = float(word)
    if not abs(t) < _TIME_LIMIT_S:
        raise ValueError(f"timestamp {word} is not a time in seconds")
    return t


def _reason(err: BaseException) -> str:
    if isinstance(err, UnicodeDecodeError):
        return f"not a text file (byte {err.start} is not UTF-8)"
    if isinstance(err, (zlib.error, EOFError, gzip.BadGzipFile)):
        return f"damaged gzip data ({err or type(err).__name__})"
    return str(getattr(err, "strerror", None) or err)


def is_carmen(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a file with a CARMEN log's name whose first message line starts with
    a CARMEN keyword."""
    p = Path(path)
    if not p.is_file() or not p.name.lower().endswith(SUFFIXES):
        return False
    try:
        for line in _lines(p):
            words = line.split(maxsplit=1)
            if not words or words[0].startswith("#"):
                continue
            return words[0] in _KEYWORDS
    except _UNREADABLE:
        return False
    return False


def _lines(path: Path) -> Iterator[str]:
    opener = gzip.open if path.name.lower().endswith(".gz") else open
    with opener(path, "rt", encoding="utf-8") as f:
        yield from f


def read_carmen(path: str | os.PathLike[str]) -> CarmenLog:
    """Parse a CARMEN log (`LogError` with the line number when a line is malformed)."""
    p = Path(path)
    readings: list[_Reading] = []
    odom: list[tuple[float, float, F64]] = []
    params: dict[str, str] = {}
    ignored: dict[str, int] = {}
    try:
        for number, line in enumerate(_lines(p), start=1):
            words = line.split()
            if not words or words[0].startswith("#"):
                continue
            kind = words[0]
            try:
                if kind in _LASERS:
                    readings.append(_laser_reading(kind, words))
                elif kind == "ODOM":
                    odom.append(
                        (_time(words[-3]), _time(words[-1]), np.array(words[1:4], np.float64))
                    )
                elif kind == "PARAM" and len(words) >= 3:
                    params[words[1]] = words[2]
                else:
                    ignored[kind] = ignored.get(kind, 0) + 1
            except (ValueError, IndexError, OverflowError) as err:
                raise LogError(f"{p}:{number}: malformed {kind} line ({err})") from err
    except _UNREADABLE as err:
        raise LogError(f"cannot read {p}: {_reason(err)}") from err
    lasers, repaired = _lasers(readings, params)
    if not lasers:
        raise LogError(f"{p}: a CARMEN log without laser messages (FLASER, ROBOTLASER1, …)")
    odometry, odometry_receive, repaired_odom = _odometry(p, odom, readings, lasers)
    if repaired or repaired_odom:
        what = [
            f"{n} {name}" for n, name in ((repaired, "laser"), (repaired_odom, "odometry")) if n
        ]
        logger.warning(
            "%s: %s stamp(s) did not increase; repaired (the file order kept, each such stamp "
            "interpolated between its neighbours)",
            p.name,
            " and ".join(what),
        )
    return CarmenLog(p, lasers, odometry, odometry_receive, params, repaired, ignored)


def _laser_reading(kind: str, w: list[str]) -> _Reading:
    laser = _LASERS[kind][0]
    stamp, receive = _time(w[-3]), _time(w[-1])
    if kind in ("FLASER", "RLASER"):
        n = int(w[1])
        ranges = np.array(w[2 : 2 + n], np.float64)
        rest = np.array(w[2 + n : 8 + n], np.float64)
        if len(ranges) != n or len(rest) != 6:
            raise ValueError(f"{n} readings announced, line too short")
        return _Reading(
            laser,
            kind,
            stamp,
            receive,
            None,
            None,
            math.inf,
            ranges,
            np.zeros(0),
            rest[:3],
            rest[3:],
        )
    start, _fov, resolution, max_range = (float(v) for v in w[2:6])
    n = int(w[8])
    ranges = np.array(w[9 : 9 + n], np.float64)
    if len(ranges) != n:
        raise ValueError(f"{n} readings announced, line too short")
    tail = w[9 + n : -3]
    remissions = np.zeros(0)
    if tail:
        m = int(float(tail[0]))
        has_remissions = kind.startswith("RAWLASER") or len(tail) - 1 - m in (11, 12)
        if has_remissions and 0 <= m <= len(tail) - 1:
            remissions = np.array(tail[1 : 1 + m], np.float64)
            tail = tail[1 + m :]
    pose = odometry = None
    if kind.startswith("ROBOTLASER"):
        values = np.array(tail[:6], np.float64)
        if len(values) != 6:
            raise ValueError("laser and robot pose missing")
        pose, odometry = values[:3], values[3:]
    if not (0 < resolution <= 2 * math.pi and abs(start) <= 4 * math.pi):
        raise ValueError(
            f"start angle {start} and angular resolution {resolution} (rad) are not a beam geometry"
        )
    return _Reading(
        laser,
        kind,
        stamp,
        receive,
        start,
        resolution,
        max_range,
        ranges,
        remissions,
        pose,
        odometry,
    )


def _flaser_geometry(n: int, laser: int, params: dict[str, str]) -> tuple[float, float]:
    """(angle_min, angle_increment) in rad of a FLASER/RLASER scan of ``n`` readings."""
    side = "front" if laser == 1 else "rear"
    fov = _param(params, f"laser_{side}_laser_fov", 180.0)
    if f"laser_{side}_laser_resolution" in params:
        step = _param(params, f"laser_{side}_laser_resolution", 1.0)
    elif n in (180, 181):
        step = 1.0
    elif n in (360, 361):
        step = 0.5
    else:
        step = fov / max(n - 1, 1)
    return math.radians(-fov / 2.0), math.radians(step)


def _param(params: dict[str, str], name: str, default: float) -> float:
    """A PARAM line's value in degrees (`LogError` unless a finite number)."""
    text = params.get(name)
    try:
        value = default if text is None else float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise LogError(f"PARAM {name} {text}: not a number of degrees")
    return value


def _no_return_value(ranges: F64, stated: float) -> float:
    """The reading that means "no return": the largest one when it repeats, else the
    message's maximum range (inf when neither says)."""
    if ranges.size == 0:
        return stated
    top = float(ranges.max())
    repeats = int(np.count_nonzero(ranges >= top - 1e-6))
    if repeats >= max(_MAX_READING_REPEATS, 1e-3 * ranges.size):
        return min(top, stated)
    return stated


def _repair(t: F64) -> tuple[F64, int]:
    """Non-increasing stamps replaced by interpolating their increasing neighbours (by index);
    returns the stamps and how many were replaced."""
    if len(t) < 2:
        return t.copy(), 0
    bad = np.zeros(len(t), bool)
    bad[1:] = t[1:] <= np.maximum.accumulate(t)[:-1]
    if not bad.any():
        return t.copy(), 0
    good = np.flatnonzero(~bad)
    out = t.copy()
    i = np.flatnonzero(bad)
    out[i] = np.interp(i, good, t[good])
    # after the last increasing stamp: a millisecond per message
    tail = i[i > good[-1]]
    out[tail] = t[good[-1]] + 1e-3 * (tail - good[-1])
    # a run between two good stamps is spread evenly (np.interp over the indices)
    return out, int(bad.sum())


def _lasers(readings: list[_Reading], params: dict[str, str]) -> tuple[dict[str, CarmenLaser], int]:
    kept: dict[int, str] = {}
    for r in readings:
        best = kept.get(r.laser)
        if best is None or _LASERS[r.kind][1] < _LASERS[best][1]:
            kept[r.laser] = r.kind
    out: dict[str, CarmenLaser] = {}
    repaired = 0
    for laser, kind in sorted(kept.items()):
        rows = [r for r in readings if r.kind == kind]
        others = {r.kind for r in readings if r.laser == laser} - {kind}
        if others:
            logger.info(
                "CARMEN laser %d: %s read, %s ignored", laser, kind, ", ".join(sorted(others))
            )
        stamps, n1 = _repair(np.array([r.stamp for r in rows]))
        receive, n2 = _repair(np.array([r.receive for r in rows]))
        repaired += max(n1, n2)
        no_return = _no_return_value(
            np.concatenate([r.ranges for r in rows]), min(r.maximum_range for r in rows)
        )
        scans = [
            _scan(r, float(t), LASER_FRAMES[laser], no_return, params)
            for r, t in zip(rows, stamps, strict=True)
        ]
        poses = [r.pose for r in rows]
        reference = np.array(poses) if all(p is not None for p in poses) else None
        topic = LASER_TOPICS[laser]
        out[topic] = CarmenLaser(topic, LASER_FRAMES[laser], kind, scans, receive, reference)
    return out, repaired


def _scan(
    r: _Reading, stamp: float, frame: str, no_return: float, params: dict[str, str]
) -> LaserScan:
    n = len(r.ranges)
    if r.angle_min is None or r.angle_increment is None:
        angle_min, increment = _flaser_geometry(n, r.laser, params)
    else:
        angle_min, increment = r.angle_min, r.angle_increment
    with np.errstate(over="ignore"):  # a reading beyond float32 becomes +inf (no return)
        ranges = r.ranges.astype(np.float32)
    if math.isfinite(no_return):
        ranges[r.ranges >= no_return - 1e-6] = np.inf
    return LaserScan(
        stamp=stamp,
        frame_id=frame,
        angle_min=angle_min,
        angle_increment=increment,
        time_increment=0.0,  # CARMEN does not log it; a SICK LMS sweeps 180° in ~13 ms
        scan_time=0.0,
        range_min=_RANGE_MIN,
        range_max=no_return,
        ranges=ranges,
        intensities=r.remissions.astype(np.float32)
        if len(r.remissions) == n
        else np.zeros(0, np.float32),
    )


def _relative(p: F64) -> F64:
    """(N − 1, 3) motion between consecutive (x, y, yaw) poses, in the earlier pose's frame."""
    c, s = np.cos(p[:-1, 2]), np.sin(p[:-1, 2])
    d = np.diff(p[:, :2], axis=0)
    dyaw = np.angle(np.exp(1j * np.diff(p[:, 2])))
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], dyaw])


def _disagreement(stamps: F64, poses: F64, t: F64, own: F64) -> tuple[float, float]:
    """Median distance between the ODOM motion (interpolated at the scan times ``t``) and the
    lasers' own odometry ``own`` from scan to scan, and the median step (m); NaN when the ODOM
    lines cover fewer than three scans."""
    inside = (t >= stamps[0]) & (t <= stamps[-1])
    if inside.sum() < 3:
        return math.nan, math.nan
    t = t[inside]
    yaw = np.unwrap(poses[:, 2])
    interp = np.column_stack(
        [
            np.interp(t, stamps, poses[:, 0]),
            np.interp(t, stamps, poses[:, 1]),
            np.interp(t, stamps, yaw),
        ]
    )
    a, b = _relative(interp), _relative(own[inside])
    return float(np.median(np.hypot(*(a - b)[:, :2].T))), float(np.median(np.hypot(*b[:, :2].T)))


def _odometry(
    path: Path,
    odom: list[tuple[float, float, F64]],
    readings: list[_Reading],
    lasers: dict[str, CarmenLaser],
) -> tuple[list[OdometrySample], F64, int]:
    """The ODOM lines as odometry samples, when they agree with the lasers' own odometry
    fields (see the module docstring); else none."""
    if len(odom) < 2:
        return [], np.zeros(0), 0
    stamps, repaired = _repair(np.array([o[0] for o in odom]))
    receive, repaired2 = _repair(np.array([o[1] for o in odom]))
    poses = np.array([o[2] for o in odom])
    first = next(iter(lasers.values()))
    carried = [r for r in readings if r.kind == first.kind]
    own = [r.odometry for r in carried]
    if carried and all(o is not None for o in own):
        laser_odometry = np.array(own)
        if first.reference is not None and np.array_equal(laser_odometry, first.reference):
            # a corrected log: its lasers' odometry fields hold the corrected poses, so the
            # ODOM lines cannot be checked against the lasers' clock without the reference
            logger.info(
                "%s: a corrected log (the lasers' odometry fields equal their poses): "
                "laser only, the ODOM lines are not used",
                path.name,
            )
            return [], np.zeros(0), 0
        gap, step = _disagreement(
            stamps, poses, np.array([s.stamp for s in first.scans]), laser_odometry
        )
        if not gap <= _ODOMETRY_AGREEMENT_M + 0.1 * step:
            logger.info(
                "%s: the ODOM lines disagree with the lasers' odometry fields (median %.3f m "
                "per scan for steps of %.3f m): laser only",
                path.name,
                gap,
                step,
            )
            return [], np.zeros(0), 0
    samples = [
        OdometrySample(
            stamp=float(t),
            frame_id="odom",
            child_frame="base_link",
            translation=np.array([x, y, 0.0]),
            rotation_xyzw=np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]),
            covariance=np.zeros((6, 6)),
        )
        for t, (x, y, yaw) in zip(stamps, poses, strict=True)
    ]
    return samples, receive, max(repaired, repaired2)
