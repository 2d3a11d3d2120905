"""Fuzzing the text readers: CARMEN logs (io/carmen.py, through `open_log` as a user's
``lasermap info`` opens one) and TUM trajectories (io/trajectories.py).

Property: any file gives a result or the project's error (`LogError` for a log, `InputError`
for a trajectory) in one line, never another exception or a warning. Files are built from the
formats' own lines with hostile numbers (NaN, inf, 1e400, huge counts, words), random lines
and bytes, plain and gzip (also gzip with bytes flipped or cut).
"""

from __future__ import annotations

import functools
import gzip
import math
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from lasermap_cli.errors import InputError, LogError
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.carmen import CarmenLog, is_carmen, read_carmen
from lasermap_cli.io.logs import LASER_SCAN, ODOMETRY, open_log
from lasermap_cli.io.trajectories import read_tum
from tests.fuzz._support import consume, fuzz_settings, result_or_domain_error

HOSTILE_NUMBERS = [
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e400",
    "-1e400",
    "1e300",
    "0",
    "-0",
    "-1",
    "4294967296",
    "99999999999999999999",
    "abc",
    "",
    "0x10",
    "1,5",
]


@pytest.fixture(scope="module")
def folder() -> Iterator[Path]:
    with tempfile.TemporaryDirectory(prefix="lasermap-fuzz-") as tmp:
        yield Path(tmp)


@functools.cache  # strategies built once: building them costs more than drawing
def _number(lo: float = -10.0, hi: float = 10.0) -> st.SearchStrategy[str]:
    return st.one_of(
        st.floats(lo, hi).map(lambda v: f"{v:.6f}"),
        st.floats(lo, hi).map(lambda v: f"{v:.6f}"),
        st.sampled_from(HOSTILE_NUMBERS),
    )


@functools.cache
def _count(n: int) -> st.SearchStrategy[str]:
    return st.one_of(
        st.just(str(n)), st.sampled_from(["-1", "0", "100000", "nan", "inf", "2.5", str(n + 1)])
    )


_BOOL = st.booleans()
_RANGE = st.one_of(_number(0, 30), st.just("81.91"))
_WORDS = st.lists(st.text(st.characters(codec="utf-8"), max_size=6), max_size=5)
_HOSTILE = st.sampled_from(HOSTILE_NUMBERS)
_KINDS = st.sampled_from(
    [
        "FLASER",
        "RLASER",
        "ROBOTLASER1",
        "ROBOTLASER2",
        "RAWLASER1",
        "RAWLASER3",
        "ODOM",
        "PARAM",
        "SYNC",
        "junk",
    ]
)


@st.composite
def _carmen_line(draw: st.DrawFn, t: float) -> str:
    """One CARMEN line of any kind the reader knows (and some it does not)."""
    kind = draw(_KINDS)
    stamp = f"{t:.6f}" if draw(_BOOL) else draw(_number(0, 100))
    receive = f"{t + 0.001:.6f}" if draw(_BOOL) else draw(_number(0, 100))
    tail = [stamp, "host", receive]
    n = draw(st.integers(0, 6))
    ranges = [draw(_RANGE) for _ in range(n)]
    if kind in ("FLASER", "RLASER"):
        words = [kind, draw(_count(n)), *ranges, *[draw(_number()) for _ in range(6)], *tail]
    elif kind.startswith(("ROBOTLASER", "RAWLASER")):
        m = draw(st.integers(0, 4))
        geometry = [draw(_number(-3.2, 3.2)) for _ in range(3)] + [
            draw(_number(0, 80)),
            draw(_number(0, 1)),
        ]
        words = [
            kind,
            draw(st.sampled_from(["0", "1", "x"])),
            *geometry,
            draw(_number()),
            draw(_count(n)),
            *ranges,
        ]
        if draw(st.booleans()):
            words += [draw(_count(m)), *[draw(_number(0, 255)) for _ in range(m)]]
        if kind.startswith("ROBOTLASER"):
            words += [draw(_number()) for _ in range(draw(st.sampled_from([11, 12, 6, 3])))]
        words += tail
    elif kind == "ODOM":
        words = [kind, *[draw(_number()) for _ in range(draw(st.sampled_from([6, 3, 2])))], *tail]
    elif kind == "PARAM":
        name = draw(
            st.sampled_from(
                [
                    "laser_front_laser_fov",
                    "laser_front_laser_resolution",
                    "laser_rear_laser_fov",
                    "robot_length",
                ]
            )
        )
        words = [kind, name, draw(_number(-400, 400))]
    elif kind == "SYNC":
        words = [kind, *tail]
    else:
        words = draw(_WORDS)
    # now and then a word is replaced or the line cut
    if words and draw(st.integers(0, 7)) == 0:
        i = draw(st.integers(0, len(words) - 1))
        if draw(st.booleans()):
            words[i] = draw(_HOSTILE)
        else:
            words = words[: i + 1]
    return " ".join(words)


@st.composite
def _carmen_file(draw: st.DrawFn) -> tuple[str, bytes]:
    """(file name, content) of a CARMEN log: lines, maybe gzip, maybe damaged."""
    lines = ["# CARMEN Logfile"] if draw(st.booleans()) else []
    for i in range(draw(st.integers(0, 8))):
        lines.append(draw(_carmen_line(0.1 * i)))
    text = "\n".join(lines) + ("\n" if draw(st.booleans()) else "")
    data = text.encode("utf-8")
    compressed = draw(st.booleans())
    name = draw(st.sampled_from(["fuzz.log", "fuzz.clf"]))
    if compressed:
        name += ".gz"
        data = gzip.compress(data, mtime=0)
        damage = draw(st.sampled_from(["none", "none", "flip", "cut"]))
        if damage == "flip" and len(data) > 10:
            i = draw(st.integers(10, len(data) - 1))
            data = data[:i] + bytes([data[i] ^ (1 << draw(st.integers(0, 7)))]) + data[i + 1 :]
        elif damage == "cut":
            data = data[: draw(st.integers(0, len(data)))]
    elif draw(st.integers(0, 9)) == 0:
        data = draw(st.binary(max_size=40)) + data
    return name, data


def _open_and_read(path: Path) -> list[object]:
    """What ``lasermap info`` and ``slam2d`` read from a log: its topics and every message."""
    with open_log(path) as log:
        out: list[object] = [log.topics(), log.start, log.end]
        for topic, info in log.topics().items():
            if info.msgtype == LASER_SCAN:
                out += [scan.points() for scan in log.scans(topic)]
            elif info.msgtype == ODOMETRY:
                out += consume(log.odometry(topic))
        return out


@fuzz_settings(600)
@given(file=_carmen_file())
def test_carmen_logs_give_a_log_or_log_error(folder: Path, file: tuple[str, bytes]) -> None:
    name, data = file
    path = folder / name
    path.write_bytes(data)
    assert isinstance(result_or_domain_error(lambda: is_carmen(path)), bool)
    out = result_or_domain_error(lambda: read_carmen(path))
    assert isinstance(out, (CarmenLog, LogError))
    if isinstance(out, CarmenLog):
        for laser in out.lasers.values():
            stamps = np.array([s.stamp for s in laser.scans])
            assert np.isfinite(stamps).all() and np.isfinite(laser.receive).all()
    opened = result_or_domain_error(lambda: _open_and_read(path))
    assert isinstance(opened, (list, LogError))


# ---------------------------------------------------------------------------- TUM


@st.composite
def _tum_file(draw: st.DrawFn) -> bytes:
    kind = draw(st.sampled_from(["rows", "rows", "rows", "text", "bytes"]))
    if kind == "bytes":
        return draw(st.binary(max_size=80))
    if kind == "text":
        return draw(st.text(max_size=60)).encode("utf-8", "surrogatepass")
    rows = []
    t = 0.0
    for _ in range(draw(st.integers(0, 6))):
        t += draw(st.sampled_from([0.1, 0.1, 0.0, -0.1]))
        cols = [f"{t:.3f}", *[draw(_number(-5, 5)) for _ in range(3)]]
        q = draw(st.lists(st.floats(-1, 1), min_size=4, max_size=4))
        cols += [f"{v:.4f}" for v in q]
        if draw(st.integers(0, 4)) == 0:
            i = draw(st.integers(0, 7))
            cols[i] = draw(st.sampled_from(HOSTILE_NUMBERS))
        if draw(st.integers(0, 9)) == 0:
            cols = cols[: draw(st.integers(0, 9))] if draw(st.booleans()) else [*cols, "0"]
        rows.append(draw(st.sampled_from([" ", "\t", "  "])).join(cols))
        if draw(st.integers(0, 5)) == 0:
            rows.append(draw(st.sampled_from(["# comment", "", "   ", "#", "t x y z qx qy qz qw"])))
    return ("\n".join(rows) + draw(st.sampled_from(["", "\n", "\r\n"]))).encode()


@fuzz_settings(800)
@given(data=_tum_file())
def test_tum_files_give_a_trajectory_or_input_error(folder: Path, data: bytes) -> None:
    path = folder / "fuzz.tum"
    path.write_bytes(data)
    out = result_or_domain_error(lambda: read_tum(path))
    assert isinstance(out, (Trajectory, InputError))
    if isinstance(out, Trajectory):
        assert np.all(np.diff(out.times) > 0)
        assert np.isfinite(out.translations).all() and np.isfinite(out.times).all()
        assert math.isclose(float(np.linalg.norm(out.rotations.as_quat()[0])), 1.0)


# ---------------------------------------------------------------------------- regressions
# inputs the properties above found; each raised something other than the domain error before

FLASER = "FLASER 3 1.0 2.0 3.0 0 0 0 0 0 0 {t} host {r}\n"


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        # zlib.error "invalid stored block lengths"
        (
            "damaged.log.gz",
            b"\x1f\x8b\x08\x00\x00\x00\x00\x00\x02\x03\x02\x00\x00\x00\x00\x00\x00\x00\x00\x00",
            "damaged gzip data",
        ),
        # ValueError "cannot convert float NaN to integer" when the log became topics
        (
            "nan.log",
            FLASER.format(t=0.1, r="nan").encode(),
            r"nan.log:1: malformed FLASER line \(timestamp nan",
        ),
        # OverflowError "cannot convert float infinity to integer"
        ("inf.log", FLASER.format(t="1e300", r=0.1).encode(), r"timestamp 1e300 is not a time"),
        # OverflowError: remission count "inf"
        (
            "remissions.log",
            b"ROBOTLASER1 0 -1.5 3.1 0.01 80 0.01 0 2 1.0 2.0 inf 0 0 0 0 0 0 0 0 0 0 0 0.1 host 0.1\n",
            r"remissions.log:1: malformed ROBOTLASER1 line",
        ),
        # RuntimeWarning "invalid value encountered in multiply": resolution inf
        (
            "geometry.log",
            b"ROBOTLASER1 0 0 0 inf 0 0 0 2 1.0 2.0 0 0 0 0 0 0 0 0 0 0 0 0.1 host 0.1\n",
            "not a beam geometry",
        ),
        # ValueError "could not convert string to float: 'abc'"
        (
            "param.log",
            b"PARAM laser_front_laser_fov abc\n" + FLASER.format(t=0.1, r=0.1).encode(),
            "PARAM laser_front_laser_fov abc: not a number",
        ),
    ],
)
def test_carmen_regressions(folder: Path, name: str, content: bytes, message: str) -> None:
    path = folder / name
    path.write_bytes(content)
    with pytest.raises(LogError, match=message):
        read_carmen(path)


def test_carmen_reading_beyond_float32_is_no_return_without_a_warning(folder: Path) -> None:
    path = folder / "huge.log"
    path.write_text(FLASER.format(t=0.1, r=0.1).replace("2.0", "1e300"))
    log = result_or_domain_error(lambda: read_carmen(path))
    assert isinstance(log, CarmenLog)
    assert np.isinf(log.lasers["/scan"].scans[0].ranges[1])


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "holds no poses"),  # before: UserWarning "loadtxt: input contained no data"
        (b"0 0 0 0 1e300 0 0 0\n", "invalid quaternions"),  # RuntimeWarning overflow
        (b"\xff\xfe\n", "not a TUM trajectory"),
        (
            b"0 0 0 0 0 0 0 1\n0 0 0 0 0 0 0 1\n",
            r"fuzz_regression.tum: trajectory times are not strictly",
        ),
    ],
)
def test_tum_regressions(folder: Path, content: bytes, message: str) -> None:
    path = folder / "fuzz_regression.tum"
    path.write_bytes(content)
    with pytest.raises(InputError, match=message):
        result_or_domain_error(lambda: read_tum(path)) and read_tum(path)
