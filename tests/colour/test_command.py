"""``lasermap colorize`` end to end on a run folder made from the tiny colour survey."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lasermap_cli.cli import main
from lasermap_cli.io.clouds import read_cloud_fields
from lasermap_cli.simulate import SimulatedSurvey, write_survey
from lasermap_cli.simulate.camera import MATERIAL_RGB
from tests.colour.conftest import TruthCloud

TOPIC = "/camera/color/image_raw"


def _run(*args: object) -> int:
    with pytest.raises(SystemExit) as done:
        main([str(a) for a in args])
    return int(done.value.code or 0)


def test_colorize_writes_las_and_ply_with_colours(
    run_dir: Path, truth_cloud: TruthCloud, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _run("colorize", run_dir, "--camera-topic", TOPIC) == 0
    assert "points coloured" in capsys.readouterr().out
    cloud, extras = read_cloud_fields(run_dir / "cloud_rgb.laz")
    np.testing.assert_allclose(cloud.xyz, truth_cloud.xyz, atol=1e-3)
    views = extras["colour_views"]
    seen = views > 0
    assert seen.mean() > 0.1
    rgb = np.column_stack([extras[c] for c in ("red", "green", "blue")]).astype(np.float64)
    assert rgb.max() > 255  # 16-bit LAS colours
    on_surface = seen & (truth_cloud.material >= 0)
    error = np.linalg.norm(
        rgb[on_surface] / 257.0 - MATERIAL_RGB[truth_cloud.material[on_surface]], axis=1
    )
    assert np.mean(error <= 40.0) >= 0.95
    assert (rgb[~seen] == 0).all()
    ply = tmp_path / "rgb.ply"
    assert _run("colorize", run_dir, "--camera-topic", TOPIC, "-o", ply, "--views", "1") == 0
    _, ply_extras = read_cloud_fields(ply)
    assert ply_extras["red"].max() <= 255
    assert set(np.unique(ply_extras["colour_views"])) <= {0, 1}


def test_colorize_bad_inputs_exit_with_the_project_codes(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _run("colorize", tmp_path, "--camera-topic", TOPIC) == 4  # not a run folder
    assert "cloud.laz, trajectory.tum missing" in capsys.readouterr().err
    assert _run("colorize", run_dir, "--camera-topic", "/nope") == 2  # no such topic
    assert "/nope" in capsys.readouterr().err
    assert _run("colorize", run_dir, "--camera-topic", "/scanner/points") == 2  # not an image
    capsys.readouterr()
    moved = tmp_path / "run"
    moved.mkdir()
    for name in ("cloud.laz", "trajectory.tum"):
        (moved / name).write_bytes((run_dir / name).read_bytes())
    assert _run("colorize", moved, "--camera-topic", TOPIC) == 4  # no report.json, no --log
    assert "pass --log" in capsys.readouterr().err
    (moved / "report.json").write_text(json.dumps({"refine": {"sections": 1}}))
    assert _run("colorize", moved, "--camera-topic", TOPIC) == 4
    assert "names no log" in capsys.readouterr().err
    assert _run("colorize", run_dir, "--camera-topic", TOPIC, "-o", tmp_path / "x.xyz") == 6
    assert "unknown cloud format" in capsys.readouterr().err


def test_simulated_colour_log_carries_the_camera(
    colour_survey: SimulatedSurvey, run_dir: Path
) -> None:
    from lasermap_cli.io.images import colour_images, read_camera_info
    from lasermap_cli.io.logs import open_log

    log = Path(json.loads((run_dir / "report.json").read_text())["refine"]["log"])
    with open_log(log) as opened:
        info = read_camera_info(opened, "/camera/color/camera_info")
        assert info.distorted and info.distortion_model == "plumb_bob"
        first = next(colour_images(opened, TOPIC))
        np.testing.assert_array_equal(first.rgb, colour_survey.rgb_frames[0].rgb)
        assert opened.extrinsic("base_link", info.frame_id) is not None


def test_colorize_reads_jpeg_from_a_ros2_log_given_by_log(
    colour_survey: SimulatedSurvey, run_dir: Path, truth_cloud: TruthCloud, tmp_path: Path
) -> None:
    config = colour_survey.config
    assert config.rgb_camera is not None
    jpeg = replace(
        colour_survey,
        config=config.model_copy(
            update={"rgb_camera": config.rgb_camera.model_copy(update={"encoding": "jpeg"})}
        ),
    )
    log = write_survey(jpeg, tmp_path / "log", "mcap")
    out = tmp_path / "rgb.laz"
    assert _run("colorize", run_dir, "--camera-topic", TOPIC, "--log", log, "-o", out) == 0
    _, extras = read_cloud_fields(out)
    seen = (extras["colour_views"] > 0) & (truth_cloud.material >= 0)
    rgb = np.column_stack([extras[c] for c in ("red", "green", "blue")]) / 257.0
    error = np.linalg.norm(rgb[seen] - MATERIAL_RGB[truth_cloud.material[seen]], axis=1)
    assert seen.sum() > 1000
    assert np.mean(error <= 40.0) >= 0.95


def test_simulate_rgb_camera_options_are_checked(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ("simulate", "-o", tmp_path / "s", "--preset", "tiny", "--rgb-camera")
    assert _run(*args, "--rgb-size", "wide") == 3
    assert "--rgb-size takes WxH" in capsys.readouterr().err
    assert _run(*args, "--rgb-encoding", "yuv422") == 3
    assert "rgb_camera.encoding" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()
