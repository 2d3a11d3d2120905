"""CARMEN logs: parsing, beam geometry, no-returns, stamp repair, odometry, and open_log."""

from __future__ import annotations

import gzip
import logging
import math
from pathlib import Path

import numpy as np
import pytest

from lasermap_cli.errors import LogError
from lasermap_cli.io.carmen import is_carmen, read_carmen
from lasermap_cli.io.logs import LASER_SCAN, ODOMETRY, detect_topics, open_log

MAX = 81.91  # a SICK LMS's no-return reading


def _write(path: Path, lines: list[str]) -> Path:
    text = "# CARMEN Logfile\n# message formats defined: PARAM ODOM FLASER\n" + "\n".join(lines)
    if path.name.endswith(".gz"):
        with gzip.open(path, "wt") as f:
            f.write(text + "\n")
    else:
        path.write_text(text + "\n")
    return path


def _ranges(i: int, n: int) -> list[float]:
    r = [round(2.0 + 0.01 * b + 0.1 * i, 3) for b in range(n)]
    for b in range(0, n, 15):  # 12 of 180 per scan: a repeated maximum
        r[b] = MAX
    return r


def _flaser(
    i: int,
    n: int,
    t: float,
    pose: tuple[float, float, float],
    odom: tuple[float, ...] | None = None,
) -> str:
    odom = pose if odom is None else odom
    values = " ".join(f"{v:g}" for v in _ranges(i, n))
    p = " ".join(f"{v:g}" for v in (*pose, *odom))
    return f"FLASER {n} {values} {p} {t:.6f} host {t + 0.001:.6f}"


def _poses(k: int) -> list[tuple[float, float, float]]:
    return [(0.1 * i, 0.02 * i, 0.01 * i) for i in range(k)]


@pytest.mark.parametrize("name", ["run.log", "run.clf", "run.log.gz", "run.clf.gz"])
def test_flaser_scans_geometry_no_returns_and_reference(tmp_path: Path, name: str) -> None:
    lines = [_flaser(i, 180, 10.0 + 0.2 * i, p) for i, p in enumerate(_poses(6))]
    path = _write(tmp_path / name, ["PARAM robot_use_laser on 0 host 0", *lines])
    assert is_carmen(path)
    log = read_carmen(path)
    assert list(log.lasers) == ["/scan"]
    laser = log.lasers["/scan"]
    assert laser.kind == "FLASER" and laser.frame == "laser" and len(laser.scans) == 6
    scan = laser.scans[2]
    assert scan.stamp == pytest.approx(10.4) and scan.frame_id == "laser"
    assert scan.angle_min == pytest.approx(-math.pi / 2)
    assert scan.angle_increment == pytest.approx(math.radians(1.0))
    assert scan.time_increment == 0.0
    # the repeated maximum reading is a no-return: +inf, and the scan's range_max
    assert scan.range_max == pytest.approx(MAX)
    assert np.all(np.isinf(scan.ranges[::15])) and np.isfinite(scan.ranges[1])
    assert scan.valid.sum() == 180 - 12
    assert scan.ranges[1] == pytest.approx(2.21)
    assert laser.receive[2] == pytest.approx(10.401)
    # the pose fields are the reference, apart from the scans
    np.testing.assert_allclose(laser.reference, np.array(_poses(6)))
    assert log.params == {"robot_use_laser": "on"}


def test_flaser_count_and_param_lines_set_the_field_of_view(tmp_path: Path) -> None:
    half = _write(
        tmp_path / "half.log", [_flaser(i, 360, 1.0 + i, p) for i, p in enumerate(_poses(3))]
    )
    scan = read_carmen(half).lasers["/scan"].scans[0]
    assert scan.angle_increment == pytest.approx(math.radians(0.5))
    assert scan.angle_min + 359 * scan.angle_increment == pytest.approx(math.radians(89.5))
    odd = _write(
        tmp_path / "odd.log", [_flaser(i, 91, 1.0 + i, p) for i, p in enumerate(_poses(3))]
    )
    assert read_carmen(odd).lasers["/scan"].scans[0].angle_increment == pytest.approx(
        math.radians(2.0)
    )
    params = [
        "PARAM laser_front_laser_fov 100 0 host 0",
        "PARAM laser_front_laser_resolution 0.25 0 host 0",
    ]
    told = _write(
        tmp_path / "told.log",
        [*params, *(_flaser(i, 401, 1.0 + i, p) for i, p in enumerate(_poses(3)))],
    )
    scan = read_carmen(told).lasers["/scan"].scans[0]
    assert scan.angle_min == pytest.approx(math.radians(-50.0))
    assert scan.angle_increment == pytest.approx(math.radians(0.25))


def test_backwards_stamps_are_repaired_with_one_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    stamps = [1.0, 2.0, 3.0, 2.9, 2.95, 5.0, 6.0]
    lines = [_flaser(i, 180, t, p) for i, (t, p) in enumerate(zip(stamps, _poses(7), strict=True))]
    path = _write(tmp_path / "back.log", lines)
    with caplog.at_level(logging.WARNING):
        log = read_carmen(path)
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "2 laser stamp(s) did not increase; repaired" in warnings[0]
    assert log.repaired_stamps == 2
    t = np.array([s.stamp for s in log.lasers["/scan"].scans])
    assert np.all(np.diff(t) > 0)
    np.testing.assert_allclose(t, [1.0, 2.0, 3.0, 3.0 + 2 / 3, 3.0 + 4 / 3, 5.0, 6.0])
    # the file order is kept: the scans still follow the poses
    np.testing.assert_allclose(log.lasers["/scan"].reference[:, 0], [0.1 * i for i in range(7)])


def _robotlaser(i: int, t: float, pose: tuple[float, float, float]) -> str:
    n = 100
    r = " ".join(f"{v:g}" for v in _ranges(i, n))
    e = " ".join("7" for _ in range(n))
    p = " ".join(f"{v:g}" for v in (*pose, *pose))
    head = f"0 {-math.radians(50):.6f} {math.radians(99):.6f} {math.radians(1):.6f} 40 0.01 0"
    return f"ROBOTLASER1 {head} {n} {r} {n} {e} {p} 0.3 0.1 0.5 0.2 0 {t:.6f} host {t:.6f}"


def _rawlaser(i: int, t: float) -> str:
    n = 50
    r = " ".join("3" for _ in range(n))
    return f"RAWLASER1 0 -1.0 2.0 0.04 40 0.01 0 {n} {r} 0 {t:.6f} host {t:.6f}"


def test_robotlaser_is_kept_over_rawlaser_of_the_same_laser(tmp_path: Path) -> None:
    lines = []
    for i, p in enumerate(_poses(4)):
        lines += [_robotlaser(i, 1.0 + i, p), _rawlaser(i, 1.0 + i)]
    log = read_carmen(_write(tmp_path / "robot.log", lines))
    laser = log.lasers["/scan"]
    assert laser.kind == "ROBOTLASER1" and len(laser.scans) == 4
    scan = laser.scans[1]
    assert len(scan.ranges) == 100
    assert scan.angle_min == pytest.approx(-math.radians(50), abs=1e-6)
    assert scan.angle_increment == pytest.approx(math.radians(1), abs=1e-6)
    np.testing.assert_array_equal(scan.intensities, np.full(100, 7.0, np.float32))
    np.testing.assert_allclose(laser.reference, np.array(_poses(4)))
    rawonly = read_carmen(_write(tmp_path / "raw.log", [_rawlaser(i, 1.0 + i) for i in range(3)]))
    assert rawonly.lasers["/scan"].kind == "RAWLASER1" and rawonly.lasers["/scan"].reference is None


def _odom(t: float, x: float, y: float, yaw: float) -> str:
    return f"ODOM {x:g} {y:g} {yaw:g} 0.5 0 0 {t:.6f} host {t:.6f}"


def test_odometry_is_offered_only_when_it_agrees_with_the_lasers_own(tmp_path: Path) -> None:
    # an uncorrected log: the lasers carry raw odometry (not their pose); ODOM agrees with it
    odo = [(0.1 * i, 0.0, 0.0) for i in range(8)]
    corrected = [(0.1 * i + 0.01 * i * i, 0.0, 0.02 * i) for i in range(8)]
    lasers = [_flaser(i, 180, 1.0 + i, corrected[i], odo[i]) for i in range(8)]
    odoms = [_odom(0.5 + 0.5 * k, 0.05 * k - 0.05, 0.0, 0.0) for k in range(18)]
    good = read_carmen(
        _write(tmp_path / "raw.log", sorted(odoms + lasers, key=lambda s: float(s.split()[-1])))
    )
    assert len(good.odometry) == 18 and good.odometry[2].frame_id == "odom"
    with open_log(tmp_path / "raw.log") as opened:
        assert opened.topics_of_type(ODOMETRY) == ["/odom"]
        sample = next(iter(opened.odometry("/odom")))
        assert sample.translation[0] == pytest.approx(-0.05) and sample.child_frame == "base_link"
    # ODOM moving twice as fast as the lasers' odometry: not offered
    fast = [_odom(0.5 + 0.5 * k, 0.1 * k, 0.0, 0.0) for k in range(18)]
    assert read_carmen(_write(tmp_path / "fast.log", fast + lasers)).odometry == []
    # a corrected log (odometry fields = poses): ODOM lines are never offered
    same = [_flaser(i, 180, 1.0 + i, odo[i]) for i in range(8)]
    assert read_carmen(_write(tmp_path / "corrected.log", odoms + same)).odometry == []


def test_open_log_serves_a_carmen_log_as_one_laserscan_topic(tmp_path: Path) -> None:
    lines = [_flaser(i, 180, 10.0 + 0.2 * i, p) for i, p in enumerate(_poses(6))]
    path = _write(tmp_path / "run.log.gz", [*lines, "NEFF 10"])
    direct = read_carmen(path).lasers["/scan"].scans
    with open_log(path) as log:
        assert log.format == "carmen"
        topics = log.topics()
        assert list(topics) == ["/scan"] and topics["/scan"].msgtype == LASER_SCAN
        assert topics["/scan"].count == 6
        assert topics["/scan"].first == pytest.approx(10.001)
        assert detect_topics(log, require_scanner=False).profiler == "/scan"
        assert log.extrinsic("base_link", "laser") is None  # no tf
        scans = list(log.scans("/scan"))
        window = list(log.messages("/scan", start=10.2, end=10.7))
    assert len(window) == 3
    assert len(scans) == len(direct)
    for a, b in zip(scans, direct, strict=True):
        assert a.stamp == pytest.approx(b.stamp, abs=1e-9) and a.frame_id == b.frame_id
        assert a.angle_min == pytest.approx(b.angle_min) and a.range_max == pytest.approx(
            b.range_max
        )
        np.testing.assert_array_equal(a.ranges, b.ranges)


def test_errors_name_the_file_and_line(tmp_path: Path) -> None:
    bad = _write(tmp_path / "bad.log", [_flaser(0, 180, 1.0, (0, 0, 0)), "FLASER 180 1 2 3"])
    with pytest.raises(LogError, match=r"bad.log:4: malformed FLASER line"):
        read_carmen(bad)
    empty = _write(tmp_path / "params.log", ["PARAM a b 0 host 0"])
    with pytest.raises(LogError, match="without laser messages"):
        read_carmen(empty)
    text = tmp_path / "notes.log"
    text.write_text("hello world\n")
    assert not is_carmen(text)
    with pytest.raises(LogError, match=r"is not a ROS 1 bag.*nor a CARMEN log"):
        open_log(text)


def test_lasermap_info_reads_a_carmen_log(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    from lasermap_cli.cli import main

    lines = [_flaser(i, 180, 10.0 + 0.2 * i, p) for i, p in enumerate(_poses(6))]
    path = _write(tmp_path / "run.clf", lines)
    with pytest.raises(SystemExit) as exc:
        main(["info", str(path), "--json"])
    assert exc.value.code in (0, None)
    data = json.loads(capsys.readouterr().out)
    assert data["format"] == "carmen" and data["message_count"] == 6
    assert data["detected"]["profiler"] == "/scan"
    assert data["topics"]["/scan"]["type"] == LASER_SCAN
