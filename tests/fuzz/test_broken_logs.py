"""A corpus of broken logs, made here from a simulated survey, through ``lasermap info`` and
``lasermap slam2d`` in-process.

The survey (preset ``tiny``, 2 s, no people) is written as a ROS 1 bag, an MCAP file and a
ROS 2 bag (MCAP storage); each is then broken in the ways a disk, a copy or a recorder breaks
logs: cut at random offsets, bytes flipped in the index (the ROS 1 bag's connection and chunk
records from ``index_pos``, the MCAP summary section) and in the message data (a few, or
hundreds in its second half so that a stage fails in mid-stream), the ROS 2 bag's
metadata.yaml damaged, and messages of the wrong type (a LaserScan connection carrying
``sensor_msgs/Imu`` bytes, and the profiler topic declared as Imu). Every random choice comes
from a generator seeded with the case's name.

Property: each command exits 0 or with a documented code (2-6), never 70 (internal error);
on failure the error is one line ``lasermap: error: …``, the last on stderr, with no traceback
(``-q``: the only other lines are warnings the library logged, one line each).
"""

from __future__ import annotations

import random
import shutil
import struct
import zlib
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from lasermap_cli.cli import main
from lasermap_cli.simulate import preset_config, simulate_survey, write_survey
from tests.io.logs_factory import TS1, TS2, imu

DOCUMENTED_FAILURES = {2, 3, 4, 5, 6}
FORMATS = ("bag", "mcap", "ros2")
PROFILER = "/profiler/scan"


@pytest.fixture(scope="module")
def intact(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The simulated survey in each format: format → log path."""
    survey = simulate_survey(preset_config("tiny", duration=2.0, people=0))
    root = tmp_path_factory.mktemp("intact")
    return {fmt: write_survey(survey, root / fmt, fmt=fmt) for fmt in FORMATS}


# ---------------------------------------------------------------------------- damage


def _data_file(log: Path) -> Path:
    """The file holding the messages (the .mcap inside a ROS 2 bag folder)."""
    return next(log.glob("*.mcap")) if log.is_dir() else log


def _index_range(path: Path) -> tuple[int, int]:
    """[start, end) of the index: from the ROS 1 bag header's ``index_pos``, or the MCAP
    footer's ``summary_start``, to the end of the file (the MCAP magic excluded)."""
    data = path.read_bytes()
    if data.startswith(b"#ROSBAG"):
        at = data.index(b"index_pos=", 0, 4096) + len(b"index_pos=")
        return struct.unpack_from("<Q", data, at)[0], len(data)
    # footer record: opcode, u64 length, u64 summary_start, u64 summary_offset_start, u32 crc
    summary_start = struct.unpack_from("<Q", data, len(data) - 8 - 20)[0]
    return (summary_start or len(data) - 8 - 29), len(data) - 8


def _flip(path: Path, rng: random.Random, lo: int, hi: int, count: int) -> None:
    data = bytearray(path.read_bytes())
    for _ in range(count):
        i = rng.randrange(lo, hi)
        data[i] ^= 1 << rng.randrange(8)
    path.write_bytes(bytes(data))


def _truncate(log: Path, rng: random.Random) -> None:
    path = _data_file(log)
    size = path.stat().st_size
    with open(path, "r+b") as f:
        f.truncate(rng.randrange(1, size))


def _flip_index(log: Path, rng: random.Random) -> None:
    path = _data_file(log)
    lo, hi = _index_range(path)
    _flip(path, rng, lo, hi, 4)


def _flip_data(log: Path, rng: random.Random) -> None:
    path = _data_file(log)
    lo, _ = _index_range(path)
    _flip(path, rng, 64, lo, 16)


def _flip_data_heavily(log: Path, rng: random.Random) -> None:
    """Hundreds of flipped bits in the second half of the message data: the readers get past
    the start of the log and fail (or not) in the middle of a stage's stream."""
    path = _data_file(log)
    lo, _ = _index_range(path)
    _flip(path, rng, lo // 2, lo, 300)


def _damage_metadata(log: Path, rng: random.Random) -> None:
    meta = log / "metadata.yaml"
    text = meta.read_text()
    i = rng.randrange(len(text))
    meta.write_text(text[:i] + rng.choice([":", "{", "\t", "- ", "", "x"]) + text[i + 1 :])


def _imu_bytes(ros1: bool) -> bytes:
    ts = TS1 if ros1 else TS2
    msg = imu(1.0)(ts)
    if ros1:
        return bytes(ts.serialize_ros1(msg, "sensor_msgs/msg/Imu"))
    return bytes(ts.serialize_cdr(msg, "sensor_msgs/msg/Imu"))


def _rewrite(log: Path, rng: random.Random, *, retype: bool) -> None:
    """Replace one profiler message's bytes with an Imu message (``retype`` False: under the
    LaserScan connection), or declare the profiler topic as Imu (``retype`` True)."""
    path = _data_file(log)
    source = path.with_name("source" + path.suffix)
    path.rename(source)
    if path.suffix == ".bag":
        _rewrite_bag(source, path, rng, retype)
    else:
        _rewrite_mcap(source, path, rng, retype)
    source.unlink()


def _rewrite_bag(source: Path, target: Path, rng: random.Random, retype: bool) -> None:
    from rosbags.rosbag1 import Reader, Writer

    with Reader(source) as reader, Writer(target) as writer:
        conns = {}
        for c in reader.connections:
            msgtype = "sensor_msgs/msg/Imu" if retype and c.topic == PROFILER else c.msgtype
            conns[c.id] = writer.add_connection(c.topic, msgtype, typestore=TS1)
        victim = rng.randrange(5, 40)
        seen = 0
        for c, t, raw in reader.messages():
            if c.topic == PROFILER:
                if retype or seen == victim:
                    raw = _imu_bytes(ros1=True)
                seen += 1
            writer.write(conns[c.id], t, raw)


def _rewrite_mcap(source: Path, target: Path, rng: random.Random, retype: bool) -> None:
    from mcap.reader import make_reader
    from mcap.writer import Writer

    imu_text = TS2.generate_msgdef("sensor_msgs/msg/Imu", ros_version=2)[0].encode()
    with open(source, "rb") as src, open(target, "wb") as dst:
        reader = make_reader(src)
        header = reader.get_header()
        writer = Writer(dst)
        writer.start(profile=header.profile, library=header.library)
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        victim = rng.randrange(5, 40)
        seen = 0
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.id not in channels:
                if retype and channel.topic == PROFILER:
                    sid = writer.register_schema("sensor_msgs/msg/Imu", "ros2msg", imu_text)
                else:
                    assert schema is not None
                    if schema.id not in schemas:
                        schemas[schema.id] = writer.register_schema(
                            schema.name, schema.encoding, schema.data
                        )
                    sid = schemas[schema.id]
                channels[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, sid, channel.metadata
                )
            data = message.data
            if channel.topic == PROFILER:
                if retype or seen == victim:
                    data = _imu_bytes(ros1=False)
                seen += 1
            writer.add_message(
                channels[channel.id], message.log_time, data, message.publish_time, message.sequence
            )
        writer.finish()


DAMAGE: dict[str, Callable[[Path, random.Random], None]] = {
    "truncate": _truncate,
    "flip-index": _flip_index,
    "flip-data": _flip_data,
    "flip-data-heavily": _flip_data_heavily,
    "metadata": _damage_metadata,
    "wrong-bytes": lambda log, rng: _rewrite(log, rng, retype=False),
    "wrong-type": lambda log, rng: _rewrite(log, rng, retype=True),
}
CASES = [
    *[(fmt, "truncate", k) for fmt in FORMATS for k in range(5)],
    *[(fmt, "flip-index", k) for fmt in FORMATS for k in range(4)],
    *[(fmt, "flip-data", k) for fmt in FORMATS for k in range(4)],
    *[(fmt, "flip-data-heavily", k) for fmt in FORMATS for k in range(2)],
    ("ros2", "metadata", 0),
    ("ros2", "metadata", 1),
    *[(fmt, "wrong-bytes", 0) for fmt in FORMATS],
    *[(fmt, "wrong-type", 0) for fmt in FORMATS],
]


def _case_id(case: tuple[str, str, int]) -> str:
    return "-".join(map(str, case))


@pytest.fixture
def broken(
    request: pytest.FixtureRequest, intact: dict[str, Path], tmp_path: Path
) -> Iterator[Path]:
    fmt, damage, _ = request.param
    source = intact[fmt]
    target = tmp_path / "log" / source.name
    target.parent.mkdir()
    if source.is_dir():
        shutil.copytree(source, target)
    else:
        shutil.copy2(source, target)
    rng = random.Random(zlib.crc32(_case_id(request.param).encode()))
    DAMAGE[damage](target, rng)
    yield target


# ---------------------------------------------------------------------------- the property


def _run(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(args)
    code = exit_info.value.code
    return (code if isinstance(code, int) else 0), capsys.readouterr().err


def _check(code: int, err: str, what: str) -> None:
    assert "Traceback" not in err, f"{what}: traceback on stderr:\n{err}"
    if code == 0:
        return
    assert code in DOCUMENTED_FAILURES, f"{what}: exit {code}: {err}"
    lines = err.strip().splitlines()
    # the error is the last line, and the only one not a log record (a warning the library
    # logged on the way, e.g. a frame missing from tf, is one line of its own)
    assert lines and lines[-1].startswith("lasermap: error: "), f"{what}:\n{err}"
    others = [line for line in lines[:-1] if not line.startswith(("WARNING ", "ERROR "))]
    assert not others, f"{what}: stderr holds more than the error line:\n{err}"


@pytest.mark.parametrize("broken", CASES, ids=[_case_id(c) for c in CASES], indirect=True)
def test_broken_log_gives_a_documented_exit(
    broken: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err = _run(["-q", "info", str(broken)], capsys)
    _check(code, err, "info")
    code, err = _run(["-q", "slam2d", str(broken), "-o", str(tmp_path / "out")], capsys)
    _check(code, err, "slam2d")


def test_the_corpus_starts_from_good_logs_and_breaks_them(
    intact: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The intact logs pass ``info``; the index ranges are inside the files; a ROS 1 bag cut
    in its index is a log error (exit 2), so the damage above reaches the readers."""
    for fmt in FORMATS:
        code, err = _run(["-q", "info", str(intact[fmt])], capsys)
        assert code == 0, err
        lo, hi = _index_range(_data_file(intact[fmt]))
        assert 0 < lo < hi <= _data_file(intact[fmt]).stat().st_size
    cut = tmp_path / "cut.bag"
    data = intact["bag"].read_bytes()
    cut.write_bytes(data[: _index_range(intact["bag"])[0] + 10])
    code, err = _run(["-q", "info", str(cut)], capsys)
    assert code == 2 and err.startswith("lasermap: error: "), err


@pytest.mark.parametrize("broken", [("mcap", "flip-data-heavily", 0)], indirect=True, ids=["mcap"])
def test_slam2d_on_stamps_out_of_order_does_not_blame_its_trajectory(
    broken: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err = _run(["-q", "slam2d", str(broken), "-o", str(tmp_path / "out")], capsys)
    assert "trajectory times are not strictly increasing" not in err, (code, err)
