"""The simulator's depth camera: off by default, and what it writes decodes to what it cast."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lasermap_cli.io.images import depth_images, read_camera_info
from lasermap_cli.io.logs import open_log
from lasermap_cli.simulate import SimulatedSurvey, preset_config, simulate_survey, write_survey
from lasermap_cli.simulate.camera import OPTICAL_FRAME

# coarse pixels: the floor changes depth by more than 5 % from row to row, an "edge"
SMALL = {"width": 40, "height": 33, "rate": 4.0, "edge_jump": 0.2}


def _short(**overrides: object) -> SimulatedSurvey:
    config = preset_config(
        "tiny", seed=5, duration=2.0, people=0, scanner_beams=4, scanner_slice_rate=5.0, **overrides
    )
    return simulate_survey(config)


def test_off_by_default_writes_nothing_of_it(tmp_path: Path) -> None:
    survey = _short()
    assert survey.config.depth_camera is None and survey.depth_frames == []
    log = write_survey(survey, tmp_path, "bag")
    with open_log(log) as opened:
        assert not [t for t in opened.topics() if t.startswith("/camera")]
        assert "camera_link" not in opened.tf().frames
    info = json.loads((tmp_path / "survey.json").read_text())
    assert "depth_camera" not in info["config"] and "depth_frames" not in info["counts"]


@pytest.mark.parametrize("encoding", ["32FC1", "16UC1"])
def test_written_depth_decodes_to_the_cast_depth(tmp_path: Path, encoding: str) -> None:
    survey = _short(depth_camera={**SMALL, "encoding": encoding})
    assert len(survey.depth_frames) == 8  # 2 s at 4 Hz
    log = write_survey(survey, tmp_path, "mcap")
    with open_log(log) as opened:
        images = list(depth_images(opened, "/camera/depth/image_raw"))
        info = read_camera_info(opened, "/camera/depth/camera_info")
        T = opened.extrinsic("base_link", OPTICAL_FRAME)
    assert (info.width, info.height, info.frame_id) == (40, 33, OPTICAL_FRAME)
    assert info.K[0, 0] == pytest.approx(20.0 / np.tan(np.radians(70.6 / 2)))
    assert T is not None and T[2, 2] == pytest.approx(-np.sin(np.radians(8.0)))  # pitched down
    for image, frame in zip(images, survey.depth_frames, strict=True):
        assert image.stamp == pytest.approx(frame.stamp, abs=1e-9)
        tol = 5e-4 if encoding == "16UC1" else 0.0  # millimetres
        np.testing.assert_allclose(image.depth, frame.depth, rtol=0, atol=tol, equal_nan=True)
        valid = np.isfinite(frame.depth)
        assert (frame.depth[valid] >= 0.5).all() and (frame.depth[valid] <= 4.5).all()
    valid_share = np.mean([np.isfinite(f.depth).mean() for f in survey.depth_frames])
    assert 0.2 < valid_share < 0.95  # missing: beyond 4.5 m, edges, dark surfaces, dropouts
