"""``lasermap info`` (human and JSON), its time checks, one-line CLI errors, and the round trip
simulator → write_survey → open_log for each of the simulator's formats."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from lasermap_cli.cli import main
from lasermap_cli.io.logs import open_log
from tests.io.logs_factory import Entry, laserscan, pointcloud, tf_message, write_log

T0 = 1_700_000_000.0
YEARS3 = 3 * 365.25 * 86400


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    out, err = capsys.readouterr()
    code = exc.value.code
    return int(code) if isinstance(code, int) else 1, out, err


def _healthy(i: int) -> list[Entry]:
    s = T0 + 0.04 * i
    cols = {
        "x": np.ones(50, np.float32),
        "y": np.zeros(50, np.float32),
        "z": np.zeros(50, np.float32),
        "t": np.arange(50, dtype=np.uint32) * 20_000,  # Ouster style: uint32 ns relative
    }
    return [
        Entry(
            "/profiler/scan",
            "sensor_msgs/msg/LaserScan",
            round(s * 1e9) + 300,
            laserscan(s, np.ones(90, np.float32)),
        ),
        Entry(
            "/scanner/points",
            "sensor_msgs/msg/PointCloud2",
            round(s * 1e9) + 500,
            pointcloud(s, cols),
        ),
    ]


@pytest.fixture(scope="module")
def small_logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("cli_logs")
    entries = [
        Entry(
            "/tf_static",
            "tf2_msgs/msg/TFMessage",
            round(T0 * 1e9),
            tf_message(
                T0,
                [
                    ("base_link", "profiler", (0.1, 0.0, 0.4), (0.0, 0.0, 0.0, 1.0)),
                    (
                        "base_link",
                        "scanner",
                        (0.0, 0.2, 0.8),
                        (0.0, 0.0, 0.7071067811865476, 0.7071067811865476),
                    ),
                ],
            ),
        )
    ]
    for i in range(25):
        entries += _healthy(i)
    return {fmt: write_log(folder / fmt, fmt, entries) for fmt in ("bag", "ros2-mcap", "mcap-ros1")}


@pytest.mark.parametrize("fmt", ["bag", "ros2-mcap", "mcap-ros1"])
def test_info_human(
    small_logs: dict[str, Path], fmt: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = _run(["info", str(small_logs[fmt])], capsys)
    assert code == 0, err
    for text in (
        "/profiler/scan",
        "sensor_msgs/msg/PointCloud2",
        "25.00",
        "relative ns",
        "base_link",
        "+90.000",
    ):
        assert text in out
    assert "profiler /profiler/scan, scanner /scanner/points" in out
    assert "Time checks: header stamps agree with receive times" in out


def test_info_json(small_logs: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(["info", str(small_logs["ros2-mcap"]), "--json"], capsys)
    assert code == 0
    data = json.loads(out)
    assert set(data) == {
        "path",
        "format",
        "size_bytes",
        "start",
        "end",
        "duration",
        "message_count",
        "topics",
        "tf",
        "detected",
        "findings",
        "checked",
    }
    assert data["format"] == "ros2-mcap" and data["message_count"] == 51
    scan = data["topics"]["/profiler/scan"]
    assert set(scan) == {
        "type",
        "count",
        "rate_hz",
        "first",
        "last",
        "frames",
        "header",
        "point_time",
    }
    assert scan["count"] == 25 and scan["rate_hz"] == pytest.approx(25.0, rel=1e-6)
    assert scan["header"]["stamp_offset"] == pytest.approx(-3e-7, abs=1e-6)
    pt = data["topics"]["/scanner/points"]["point_time"]
    assert (pt["field"], pt["format"], pt["unit"], pt["relative"]) == (
        "t",
        "relative ns",
        "ns",
        True,
    )
    assert pt["span_max"] == pytest.approx(49 * 20e-6, abs=1e-9)
    static = {(s["parent"], s["child"]): s for s in data["tf"]["static"]}
    assert static[("base_link", "scanner")]["translation"] == pytest.approx([0.0, 0.2, 0.8])
    assert static[("base_link", "scanner")]["rpy_deg"] == pytest.approx([0.0, 0.0, 90.0])
    assert data["detected"] == {
        "profiler": "/profiler/scan",
        "scanner": "/scanner/points",
        "scanner_kind": "pointcloud2",
        "error": None,
    }
    assert data["findings"] == []


def test_info_reports_time_problems(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    entries: list[Entry] = []
    stamps = [T0 + 0.04 * i for i in range(40)]
    stamps[10] = stamps[9]  # duplicated
    stamps[20], stamps[21] = stamps[21], stamps[20]  # out of order
    for i, s in enumerate(stamps):
        recv = T0 + 0.04 * i + (2.0 if i >= 30 else 0.0)  # a 2 s gap in the recording
        entries.append(
            Entry(
                "/profiler/scan",
                "sensor_msgs/msg/LaserScan",
                round(recv * 1e9),
                laserscan(s, np.ones(8, np.float32)),
            )
        )
        # the scanner runs on its own clock, three years behind; its points carry absolute s
        own = recv - YEARS3
        cols = {
            "x": np.ones(4, np.float32),
            "y": np.ones(4, np.float32),
            "z": np.ones(4, np.float32),
            "timestamp": own + np.arange(4) * 1e-3,
        }
        entries.append(
            Entry(
                "/scanner/points",
                "sensor_msgs/msg/PointCloud2",
                round(recv * 1e9) + 100,
                pointcloud(own, cols),
            )
        )
    path = write_log(tmp_path / "bad", "mcap-ros2", entries)
    code, out, _ = _run(["info", str(path), "--json"], capsys)
    assert code == 0
    data = json.loads(out)
    findings = "\n".join(data["findings"])
    assert (
        "/scanner/points: header stamps are 3.0 years" in findings
        and "behind the log's receive times: the sensor runs on its own clock" in findings
    )
    assert "/profiler/scan: 1 duplicated header stamp(s)" in findings
    assert "/profiler/scan: 1 header stamp(s) go backwards" in findings
    assert (
        "/profiler/scan: 1 gap(s) longer than 5× the median period (40.0 ms); longest 2.04 s"
        in findings
    )
    assert "/profiler/scan: the header clock jumps" in findings
    assert data["topics"]["/scanner/points"]["point_time"]["format"] == "absolute s"
    code, out, _ = _run(["info", str(path)], capsys)
    assert code == 0 and "finding(s)" in out and "runs on its own clock" in out


def _one_line_error(code: int, out: str, err: str) -> str:
    assert code == 2, (out, err)
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("lasermap: error: ")
    return lines[0]


def test_cli_errors(
    tmp_path: Path, small_logs: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    line = _one_line_error(*_run(["info", str(tmp_path / "nope.bag")], capsys))
    assert "log not found" in line
    (tmp_path / "folder").mkdir()
    line = _one_line_error(*_run(["info", str(tmp_path / "folder")], capsys))
    assert "not a ROS 2 bag (no metadata.yaml)" in line
    truncated = tmp_path / "cut.bag"
    data = small_logs["bag"].read_bytes()
    truncated.write_bytes(data[: len(data) // 2])
    line = _one_line_error(*_run(["info", str(truncated)], capsys))
    assert "truncated or corrupt log?" in line
    line = _one_line_error(
        *_run(["info", str(small_logs["bag"]), "--scanner-topic", "/velodyne_points"], capsys)
    )
    assert (
        "no topic '/velodyne_points' (topics: /profiler/scan, /scanner/points, /tf_static)" in line
    )
    line = _one_line_error(
        *_run(["info", str(small_logs["bag"]), "--profiler-topic", "/scanner/points"], capsys)
    )
    assert "has type sensor_msgs/msg/PointCloud2, expected sensor_msgs/msg/LaserScan" in line


def test_console_script_error_has_no_traceback(tmp_path: Path, small_logs: dict[str, Path]) -> None:
    cut = tmp_path / "cut.mcap"
    shutil.copy(small_logs["mcap-ros1"], cut)
    cut.write_bytes(cut.read_bytes()[:-100])
    exe = Path(sys.executable).with_name("lasermap")
    proc = subprocess.run([str(exe), "info", str(cut)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert proc.stderr.startswith("lasermap: error: cannot read ")


# --------------------------------------------------------------------------- simulator round trip


@pytest.fixture(scope="module")
def survey() -> Any:
    simulate = pytest.importorskip("lasermap_cli.simulate")
    return simulate.simulate_survey(
        simulate.preset_config("tiny", duration=3.0, stand_time=0.5, people=0)
    )


@pytest.fixture(scope="module")
def survey_logs(survey: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from lasermap_cli.simulate import write_survey

    folder = tmp_path_factory.mktemp("survey")
    return {fmt: write_survey(survey, folder / fmt, fmt=fmt) for fmt in ("bag", "ros2", "mcap")}


@pytest.mark.parametrize("fmt", ["bag", "ros2", "mcap"])
def test_simulated_survey_round_trip(
    survey: Any, survey_logs: dict[str, Path], fmt: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with open_log(survey_logs[fmt]) as log:
        scans = list(log.scans("/profiler/scan"))
        assert len(scans) == len(survey.profiler_scans)
        for got, want in zip(scans, survey.profiler_scans, strict=True):
            assert got.stamp == pytest.approx(want.stamp, abs=1e-9)
            assert got.frame_id == want.frame_id
            np.testing.assert_array_equal(got.ranges, want.ranges)
            assert got.angle_increment == pytest.approx(want.angle_increment, rel=1e-6)
        slices = list(log.slices("/scanner/points"))
        assert len(slices) == len(survey.scanner_slices)
        for got_s, want_s in zip(slices, survey.scanner_slices, strict=True):
            assert got_s.stamp == pytest.approx(want_s.stamp, abs=1e-9)
            # the log stores float32 coordinates and times relative to the stamp
            np.testing.assert_allclose(got_s.xyz, want_s.xyz, atol=1e-5, rtol=1e-6)
            np.testing.assert_allclose(got_s.time, want_s.time, atol=1e-6, rtol=0)
            np.testing.assert_allclose(got_s.intensity, want_s.intensity, rtol=1e-6)
        points = sum(len(b) for b in log.slice_batches("/scanner/points", max_points=20_000))
        assert points == sum(len(s) for s in survey.scanner_slices)
        tf = log.tf()
        guess = survey.guess_rig.sensor("scanner").T_base_sensor
        np.testing.assert_allclose(tf.lookup("base_link", "scanner"), guess, atol=1e-9)
    code, out, err = _run(["info", str(survey_logs[fmt]), "--json"], capsys)
    assert code == 0, err
    data = json.loads(out)
    assert data["detected"]["profiler"] == "/profiler/scan"
    assert data["detected"]["scanner"] == "/scanner/points"
    assert data["topics"]["/scanner/points"]["point_time"]["format"] == "relative s"
    assert data["findings"] == []
