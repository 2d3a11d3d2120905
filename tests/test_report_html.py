"""report.html renders: every referenced image exists, missing inputs never crash the page."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from lasermap_cli.evaluate import evaluate_survey, write_evaluation
from lasermap_cli.report import update_report
from lasermap_cli.report_html import numeric_series, write_report_html

from .evaluate import synthetic


def _images(page: Path) -> list[str]:
    return re.findall(r"<img src='([^']+)'", page.read_text())


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


@pytest.fixture(scope="module")
def full_out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("report")
    out = root / "out"
    synthetic.write_ground_truth(root / "gt")
    synthetic.write_outputs(out, points=50_000)
    write_evaluation(out, evaluate_survey(out, root / "gt", max_points=20_000))
    update_report(out, "slam2d", {"wall_s": 12.5, "scans": 1000})
    update_report(
        out,
        "calibrate",
        {
            "wall_s": 30.0,
            "scanner": {
                "stages": [
                    {"sigma": 0.1, "entropy": [5.0, 4.8, 4.7]},
                    {"sigma": 0.05, "entropy": [4.2, 4.1, 4.05]},
                ]
            },
        },
    )
    update_report(
        out,
        "refine",
        {
            "wall_s": 20.0,
            "residual_rms_per_iteration": [0.05, 0.03, 0.02],
            "residual_histogram": {"edges": [0.0, 0.01, 0.02, 0.03], "counts": [100, 50, 10]},
        },
    )
    return out


def test_full_report_references_existing_images(full_out: Path) -> None:
    from lasermap_cli.io.grids import write_png_preview

    write_png_preview(full_out / "map_2d.png", synthetic.gt_grid())
    page = write_report_html(full_out)
    assert page == full_out / "report.html"
    images = _images(page)
    assert set(images) == {
        "figures/trajectory_map.png",
        "figures/cloud_views.png",
        "figures/entropy.png",
        "figures/residuals.png",
        "figures/timing.png",
        "map_2d.png",  # written by a stage, included as it is
    }
    for image in images:
        width, height = _png_size(full_out / image)
        assert width > 200 and height > 200
    text = page.read_text()
    assert "not available" not in text
    assert "slam2d" in text and "scans" in text  # the stage figures table
    assert "ATE RMSE 3.4" in text  # the evaluation table (2 cm per axis: 3.4 cm)
    assert not list((full_out / "figures").glob(".*tmp*"))


def test_missing_inputs_say_not_available(tmp_path: Path) -> None:
    page = write_report_html(tmp_path)
    text = page.read_text()
    assert _images(page) == []
    for reason in (
        "not available: map_2d.yaml, trajectory_2d.tum and trajectory.tum not found",
        "not available: cloud_unwound.laz and cloud.laz not found",
        "not available: report.json has no calibrate section",
        "not available: report.json has no refine section",
        "not available: report.json has no stage with wall_s",
        "not available: no evaluation.json",
    ):
        assert reason in text


def test_broken_inputs_spoil_only_their_panel(tmp_path: Path) -> None:
    (tmp_path / "trajectory.tum").write_text("not a trajectory\n")
    (tmp_path / "cloud.laz").write_bytes(b"LASF")
    update_report(tmp_path, "calibrate", {"wall_s": 1.0, "entropy_per_iteration": [3.0, 2.0]})
    page = write_report_html(tmp_path)
    text = page.read_text()
    assert _images(page) == ["figures/entropy.png", "figures/timing.png"]
    assert "not available: InputError:" in text and "trajectory.tum" in text
    assert "not a readable LAS/LAZ cloud" in text

    (tmp_path / "report.json").write_text("{broken")
    text = write_report_html(tmp_path).read_text()
    assert "not available: report.json has no calibrate section" in text
    assert not (tmp_path / "figures" / "entropy.png").exists()  # stale figure removed


def test_numeric_series_walks_lists_of_sections() -> None:
    section = {
        "a": {"entropy": [1, 2.5]},
        "stages": [{"entropy": [3, 2]}, {"entropy": [1.0]}, {"other": [1, 2]}],
        "entropy_flag": [True, False],
    }
    found = list(numeric_series(section, ("entropy",)))
    assert found == [("a.entropy", [1.0, 2.5]), ("stages[0].entropy", [3.0, 2.0])]


def test_headless_browser_screenshot(full_out: Path, tmp_path: Path) -> None:
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("chromium is not installed")
    page = full_out / "report.html"
    if not page.is_file():
        write_report_html(full_out)
    shot = tmp_path / "shot.png"
    subprocess.run(
        [
            browser,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            f"--user-data-dir={tmp_path / 'profile'}",
            f"--screenshot={shot}",
            "--window-size=1200,2000",
            page.resolve().as_uri(),
        ],
        check=True,
        capture_output=True,
        timeout=60,
    )
    assert _png_size(shot) == (1200, 2000)
    # a rendered page is not blank: the figures put many distinct grey levels on it
    from matplotlib.image import imread

    pixels = imread(shot)
    assert len(np.unique(pixels[..., :3].reshape(-1, 3), axis=0)) > 50
