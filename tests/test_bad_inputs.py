"""Inputs that leave a stage nothing to work with, stamps out of order, and outputs that cannot
be written: one line, the documented exit code, and no output from nothing (issue 23)."""

from __future__ import annotations

import errno
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from lasermap_cli.io.ordering import StampOrder, in_stamp_order
from tests.cli_runner import run_captured
from tests.io.logs_factory import Entry, laserscan, write_log
from tests.slam2d.walls import loop_path, make_scans, room_walls

SCAN = "sensor_msgs/msg/LaserScan"


def _main(argv: list[str], capsys: Any) -> tuple[int, str]:
    code, _, err = run_captured(argv, capsys)
    return code, err


def _errors(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("lasermap: error")]


def _scan_log(path: Path, *, ranges: Any = None, swap_every: int = 0, duplicate: int = -1) -> Path:
    """A walk around a room as a bag of LaserScans; ``swap_every`` delivers every n-th pair of
    scans in swapped order (stamps kept), ``duplicate`` repeats one scan."""
    times, poses = loop_path(8.0, 10.0)
    scans = make_scans(room_walls(), times, poses, beams=361)
    order = list(range(len(scans)))
    if swap_every:
        for i in range(3, len(order) - 1, swap_every):
            order[i], order[i + 1] = order[i + 1], order[i]
    if duplicate >= 0:
        order.insert(duplicate + 1, order[duplicate])
    entries = []
    for arrival, k in enumerate(order):
        r = scans[k].ranges if ranges is None else np.full_like(scans[k].ranges, ranges)
        stamp = 1_700_000_000.0 + scans[k].stamp
        build = laserscan(
            stamp,
            r,
            angle_min=scans[k].angle_min,
            angle_increment=scans[k].angle_increment,
            time_increment=0.0,
        )
        entries.append(
            Entry("/scan", SCAN, int((1_700_000_000.0 + 0.1 * arrival) * 1e9) + 1, build)
        )
    return write_log(path, "bag", entries)


def test_stamp_order_sorts_within_the_window_and_counts_what_it_dropped() -> None:
    order = StampOrder()
    out = list(in_stamp_order([1.0, 3.0, 2.0, 2.0, 5.0, 4.0, 0.0], float, order, window=3))
    assert out == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert (order.messages, order.duplicates, order.too_late) == (7, 1, 1)
    assert order.describe("scans") is not None
    assert StampOrder().describe("scans") is None


@pytest.mark.parametrize("value", [np.nan, np.inf, 0.0])
def test_a_log_without_valid_returns_fails_and_writes_nothing(
    value: float, tmp_path: Path, capsys: Any
) -> None:
    log = _scan_log(tmp_path / "log", ranges=value)
    out = tmp_path / "out"
    code, err = _main(["slam2d", str(log), "-o", str(out)], capsys)
    assert code == 5, err
    assert len(_errors(err)) == 1 and "has a valid return" in _errors(err)[0]
    assert "Traceback" not in err and "UserWarning" not in err
    assert not [p for p in out.iterdir() if p.suffix in (".tum", ".pgm", ".yaml", ".png")]


def test_scans_out_of_order_are_sorted_and_duplicates_dropped(tmp_path: Path, capsys: Any) -> None:
    from lasermap_cli.io.trajectories import read_tum

    clean = _scan_log(tmp_path / "clean")
    messy = _scan_log(tmp_path / "messy", swap_every=7, duplicate=20)
    assert _main(["slam2d", str(clean), "-o", str(tmp_path / "a")], capsys)[0] == 0
    code, err = _main(["slam2d", str(messy), "-o", str(tmp_path / "b")], capsys)
    assert code == 0, err
    assert "arrived out of stamp order" in err and "repeated stamp" in err
    a, b = (
        read_tum(tmp_path / "a" / "trajectory_2d.tum"),
        read_tum(tmp_path / "b" / "trajectory_2d.tum"),
    )
    np.testing.assert_array_equal(a.times, b.times)
    np.testing.assert_allclose(a.translations, b.translations, atol=1e-9)


@pytest.mark.parametrize("where", ["under_a_file", "a_file", "proc"])
def test_an_unusable_output_fails_before_the_work(
    where: str, tmp_path: Path, capsys: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    import lasermap_cli.stages.slam2d as stage

    log = _scan_log(tmp_path / "log")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    out = {"under_a_file": blocker / "out", "a_file": blocker, "proc": Path("/proc/lasermap")}[
        where
    ]

    def never(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("the tracking ran before the output was checked")

    monkeypatch.setattr(stage, "run_slam2d", never)
    code, err = _main(["slam2d", str(log), "-o", str(out)], capsys)
    assert code == 6, err
    assert len(_errors(err)) == 1 and "internal error" not in err


def test_a_full_disk_is_named_and_leaves_no_output(
    tmp_path: Path, capsys: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    import lasermap_cli.stages.slam2d as stage

    log = _scan_log(tmp_path / "log")
    real = stage.write_map_server

    def full(path: Path, *args: Any, **kwargs: Any) -> Any:
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(stage, "write_map_server", full)
    out = tmp_path / "out"
    code, err = _main(["slam2d", str(log), "-o", str(out)], capsys)
    assert code == 6, err
    assert len(_errors(err)) == 1 and "no space left on the device" in err
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) in (
        [],
        ["report.json"],
    )
    assert not (out / "trajectory_2d.tum").exists()  # the stage's outputs appear together
    assert real is not None


def test_info_on_a_topic_without_messages_prints_no_times(tmp_path: Path, capsys: Any) -> None:
    from rosbags.rosbag1 import Writer

    from tests.io.logs_factory import TS1

    path = tmp_path / "empty_topic.bag"
    with Writer(path) as writer:
        writer.add_connection("/empty", "sensor_msgs/msg/LaserScan", typestore=TS1)
        scan = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=TS1)
        message = laserscan(1_700_000_000.0, np.ones(10, np.float32))(TS1)
        writer.write(scan, 1_700_000_000_000_000_000, TS1.serialize_ros1(message, scan.msgtype))
    code, _ = _main(["info", str(path)], capsys)
    out = capsys.readouterr().out
    assert code == 0 and "-1700000000" not in out


def test_a_missing_topic_fails_before_any_stage(tmp_path: Path, capsys: Any) -> None:
    log = _scan_log(tmp_path / "log")
    out = tmp_path / "out"
    code, err = _main(["run", str(log), "-o", str(out), "--scanner-topic", "/nope"], capsys)
    assert code == 2 and "no topic '/nope'" in err and not out.exists()


def test_a_bad_option_is_named_as_the_option(tmp_path: Path, capsys: Any) -> None:
    log = _scan_log(tmp_path / "log")
    traj = tmp_path / "t.tum"
    traj.write_text("0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n")
    argv = ["unwind", str(log), "-t", str(traj), "-o", str(tmp_path / "c.laz"), "--min-range", "-3"]
    code, err = _main(argv, capsys)
    assert code == 3 and "command-line option: 'min_range'" in err and "defaults" not in err


def test_a_corrupt_laz_is_one_line(tmp_path: Path, capsys: Any) -> None:
    from lasermap_cli.cloud import Cloud
    from lasermap_cli.io.clouds import write_cloud

    good = write_cloud(
        tmp_path / "c.laz", Cloud.from_xyz(np.random.default_rng(0).normal(size=(50_000, 3)))
    )
    bad = tmp_path / "bad.laz"
    bad.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    code, err = _main(
        ["export-map", str(bad), "--format", "ply", "-o", str(tmp_path / "x.ply")], capsys
    )
    assert code == 4 and len([line for line in err.splitlines() if line.strip()]) == 1, err


def test_ctrl_c_says_where_it_stopped_and_that_a_rerun_resumes(
    tmp_path: Path, capsys: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    import lasermap_cli.stages.slam2d as stage

    def interrupted(*args: Any, **kwargs: Any) -> Any:
        raise KeyboardInterrupt

    monkeypatch.setattr(stage, "run_slam2d", interrupted)
    code, err = _main(["run", str(_scan_log(tmp_path / "log")), "-o", str(tmp_path / "o")], capsys)
    assert code == 130
    assert "interrupted during stage slam2d" in _errors(err)[0] and "resumes" in err
    assert len(_errors(err)) == 1


def test_too_little_free_space_fails_before_any_stage(
    tmp_path: Path, capsys: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    import shutil as shutil_module
    from collections import namedtuple

    log = _scan_log(tmp_path / "log")
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil_module, "disk_usage", lambda path: usage(10**9, 10**9, 1000))
    out = tmp_path / "out"
    code, err = _main(["run", str(log), "-o", str(out)], capsys)
    assert code == 6 and "MiB free on its device" in _errors(err)[0], err
    assert not (out / "config.yaml").exists()


def test_a_lost_track_fails_unless_partial_runs_are_allowed(tmp_path: Path, capsys: Any) -> None:
    """Half the walk's scans see nothing usable (a sensor blinded mid-walk): the verdict says
    the track was lost, the stage fails with one line and writes nothing; --allow-partial keeps
    the run with a warning."""
    times, poses = loop_path(8.0, 10.0)
    scans = make_scans(room_walls(), times, poses, beams=361)
    entries = []
    for k, scan in enumerate(scans):
        ranges = scan.ranges if k < len(scans) // 2 else np.full_like(scan.ranges, np.inf)
        stamp = 1_700_000_000.0 + scan.stamp
        build = laserscan(
            stamp,
            ranges,
            angle_min=scan.angle_min,
            angle_increment=scan.angle_increment,
            time_increment=0.0,
        )
        entries.append(Entry("/scan", SCAN, int(stamp * 1e9) + 1, build))
    log = write_log(tmp_path / "blind", "bag", entries)
    code, err = _main(["slam2d", str(log), "-o", str(tmp_path / "a")], capsys)
    assert code == 5 and "lost track" in _errors(err)[0] and "allow" in _errors(err)[0], err
    assert not (tmp_path / "a" / "trajectory_2d.tum").exists()
    code, err = _main(["slam2d", str(log), "-o", str(tmp_path / "b"), "--allow-partial"], capsys)
    assert code == 0 and "lost track" in err and (tmp_path / "b" / "trajectory_2d.tum").is_file()


def test_the_profilers_time_offset_in_a_rig_reaches_slam2d(tmp_path: Path, capsys: Any) -> None:
    """Issue 23 item 4: the profiler's ``time_offset`` from a rig file moves its scans' times
    (it was ignored; only the scanner's was applied)."""
    from lasermap_cli.io.trajectories import read_tum

    log = _scan_log(tmp_path / "log")
    rig = tmp_path / "rig.yaml"
    rig.write_text("sensors:\n  profiler:\n    frame: profiler\n    time_offset: 0.25\n")
    assert _main(["slam2d", str(log), "-o", str(tmp_path / "a")], capsys)[0] == 0
    assert _main(["slam2d", str(log), "-o", str(tmp_path / "b"), "--rig", str(rig)], capsys)[0] == 0
    a = read_tum(tmp_path / "a" / "trajectory_2d.tum")
    b = read_tum(tmp_path / "b" / "trajectory_2d.tum")
    np.testing.assert_allclose(b.times - a.times, 0.25, atol=1e-6)
    np.testing.assert_allclose(b.translations, a.translations, atol=1e-6)
