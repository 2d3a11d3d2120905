"""``lasermap depth2scan`` end to end on a tiny simulated log, then slam2d on its virtual scans."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from lasermap_cli.cli import main
from lasermap_cli.io.images import CAMERA_INFO, IMAGE, depth_images
from lasermap_cli.io.logs import open_log
from lasermap_cli.simulate import SimulatedSurvey
from tests.depth.test_images import _camera_info
from tests.io.logs_factory import Entry, header, write_log

DEPTH = "/camera/depth/image_raw"


def _run(*args: str) -> int:
    with pytest.raises(SystemExit) as done:
        main([str(a) for a in args])
    return int(done.value.code or 0)


@pytest.fixture(scope="module")
def virtual_log(depth_log: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("d2s") / "rgbd.bag"
    assert (
        _run(
            "depth2scan",
            depth_log,
            "--depth-topic",
            DEPTH,
            "--virtual-frame",
            "profiler",
            "-o",
            out,
        )
        == 0
    )
    return out


def test_depth2scan_adds_one_scan_per_image(depth_log: Path, virtual_log: Path) -> None:
    with open_log(depth_log) as log_in, open_log(virtual_log) as log_out:
        before, after = log_in.topics(), log_out.topics()
        assert {t: i.count for t, i in after.items() if t in before} == {
            t: i.count for t, i in before.items()
        }
        stamps = [img.stamp for img in depth_images(log_in, DEPTH)]
        scans = list(log_out.scans("/profiler/depth_scan"))
    assert [s.stamp for s in scans] == pytest.approx(stamps, abs=1e-9)
    assert {s.frame_id for s in scans} == {"profiler"}
    assert all(s.time_increment == 0.0 and len(s.ranges) == 240 for s in scans)
    ranges = np.stack([s.ranges for s in scans])
    assert not np.isnan(ranges).any()  # no return is +inf, never NaN
    assert 0.1 < np.isfinite(ranges).mean() < 0.6  # the camera covers 70° of the 120° scan


def test_virtual_pose_adds_its_static_tf_and_writes_mcap(depth_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "rgbd.mcap"
    pose = "0.15,0.02,-0.1,3,-4,10"
    assert (
        _run("depth2scan", depth_log, "--depth-topic", DEPTH, "--virtual-pose", pose, "-o", out)
        == 0
    )
    with open_log(out) as log:
        T = log.extrinsic("base_link", "virtual_laser")
        count = log.topics()["/virtual_laser/depth_scan"].count
        depth_count = log.topics()[DEPTH].count
    assert T is not None and count == depth_count > 0
    np.testing.assert_allclose(T[:3, 3], [0.15, 0.02, -0.1], atol=1e-9)
    # and back into a ROS 1 bag: the converted and the added messages of one type share one
    # definition (a ROS 1 definition generated from ROS 2 types has another MD5: unreadable)
    back = tmp_path / "back.bag"
    args = ["--virtual-frame", "profiler", "-o", back]
    assert _run("depth2scan", out, "--depth-topic", DEPTH, *args) == 0
    with open_log(back) as log:
        scans = list(log.scans("/profiler/depth_scan"))
        assert len(scans) == depth_count == len(list(log.scans("/virtual_laser/depth_scan")))
        assert log.extrinsic("base_link", "virtual_laser") is not None


def test_errors_are_one_line(
    depth_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    def image_of(encoding: str) -> Any:
        def image(ts: Any) -> Any:
            return ts.types[IMAGE](
                header=header(ts, 1.0, "depth_optical"),
                height=1,
                width=2,
                encoding=encoding,
                is_bigendian=0,
                step=4,
                data=np.zeros(4, np.uint8),
            )

        return image

    bare = write_log(
        tmp_path / "bare",
        "mcap-ros2",
        [Entry("/cam/depth", IMAGE, 1_000_000_000, image_of("16UC1"))],
    )
    assert _run("depth2scan", bare, "--depth-topic", "/cam/depth", "-o", tmp_path / "o.bag") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "no sensor_msgs/CameraInfo for /cam/depth (CameraInfo topics: none)" in err
    assert _run("depth2scan", depth_log, "--depth-topic", DEPTH, "-o", tmp_path / "o.txt") == 6
    assert "name a .bag (ROS 1) or .mcap (ROS 2) file" in capsys.readouterr().err
    args = ["--virtual-frame", "profiler", "--virtual-pose", "0,0,0,0,0,0"]
    assert (
        _run("depth2scan", depth_log, "--depth-topic", DEPTH, *args, "-o", tmp_path / "o.bag") == 2
    )
    assert "not both" in capsys.readouterr().err

    def info(ts: Any) -> Any:
        return _camera_info(ts, [500.0, 0, 1.0, 0, 500.0, 0.5, 0, 0, 1.0], [])

    rgb = write_log(
        tmp_path / "rgb",
        "bag",
        [
            Entry("/cam/camera_info", CAMERA_INFO, 1_000_000_000, info),
            Entry("/cam/depth", IMAGE, 1_000_000_000, image_of("rgb8")),
        ],
    )
    args = ["--virtual-frame", "depth_optical", "-o", tmp_path / "o.bag"]
    assert _run("depth2scan", rgb, "--depth-topic", "/cam/depth", *args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "encoding 'rgb8' is not depth" in err
    args = ["--virtual-frame", "nowhere"]
    assert (
        _run("depth2scan", depth_log, "--depth-topic", DEPTH, *args, "-o", tmp_path / "o.bag") == 2
    )
    assert "no transform nowhere → camera_depth_optical_frame" in capsys.readouterr().err
    assert not (tmp_path / "o.bag").exists()


def test_slam2d_maps_the_virtual_scans_like_the_laser(
    depth_survey: SimulatedSurvey,
    virtual_log: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """slam2d on the virtual scans (wheel odometry as the prior) makes a map whose walls the
    laser's map has too (paper 003's comparison, with `compare-maps`)."""
    for name, topic in (("virtual", "/profiler/depth_scan"), ("laser", "/profiler/scan")):
        code = _run(
            "-q",
            "slam2d",
            virtual_log,
            "--profiler-topic",
            topic,
            "--odometry-topic",
            "/odom",
            "-o",
            tmp_path / name,
        )
        assert code == 0, name
    capsys.readouterr()
    assert (
        _run(
            "compare-maps",
            tmp_path / "virtual/map_2d.yaml",
            tmp_path / "laser/map_2d.yaml",
            "--json",
        )
        == 0
    )
    figures = json.loads(capsys.readouterr().out)
    # what the camera saw agrees with the laser: its occupied cells lie on the laser's walls
    # and the cells both maps know mostly agree (its 70° view knows far fewer cells: Δ over
    # every cell is large)
    assert figures["occupied_precision"] >= 0.9, figures
    assert figures["delta_known_percent"] <= 5.0, figures
    assert figures["occupied_a"] > 50


def test_info_lists_the_camera(depth_log: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _run("info", depth_log, "--no-check", "--json") == 0
    topics = json.loads(capsys.readouterr().out)["topics"]
    assert topics[DEPTH]["image"] == {"width": 128, "height": 106, "encoding": "32FC1"}
    assert topics["/camera/depth/camera_info"]["image"]["encoding"] == "plumb_bob"
    assert topics[DEPTH]["rate_hz"] == pytest.approx(5.0, rel=1e-3)
    assert "image" not in topics["/profiler/scan"]
