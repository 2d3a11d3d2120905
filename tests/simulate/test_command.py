"""``lasermap simulate`` in-process: files written, report section, one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lasermap_cli.cli import main


def _run(args: list[str]) -> int:
    with pytest.raises(SystemExit) as exc:
        main(args)
    return int(exc.value.code or 0)


def test_simulate_writes_log_and_ground_truth(tmp_path: Path) -> None:
    out = tmp_path / "out"
    code = _run(
        [
            "simulate",
            "-o",
            str(out),
            "--preset",
            "tiny",
            "--duration",
            "2",
            "--format",
            "mcap",
            "--seed",
            "5",
            "--people",
            "0",
            "--compression",
            "zstd",
        ]
    )
    assert code == 0
    for name in (
        "survey.mcap",
        "gt_trajectory.tum",
        "gt_rig.yaml",
        "gt_scene.ply",
        "gt_occupancy.pgm",
        "gt_occupancy.yaml",
        "gt_navigation.pgm",
        "gt_navigation.yaml",
        "survey.json",
        "report.json",
    ):
        assert (out / name).is_file(), name
    info = json.loads((out / "survey.json").read_text())
    assert info["config"]["seed"] == 5 and info["config"]["people"] == 0
    report = json.loads((out / "report.json").read_text())
    assert report["simulate"]["scanner_slices"] == info["counts"]["scanner_slices"]


def test_simulate_rejects_bad_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _run(["simulate", "-o", str(tmp_path), "--format", "zip"]) == 3
    assert (
        "lasermap: error: unknown --format 'zip' (known: bag, ros2, mcap)"
        in capsys.readouterr().err
    )
    assert _run(["simulate", "-o", str(tmp_path), "--preset", "huge"]) == 3
    assert "unknown simulation preset 'huge'" in capsys.readouterr().err
    code = _run(
        [
            "simulate",
            "-o",
            str(tmp_path),
            "--preset",
            "tiny",
            "--duration",
            "2",
            "--compression",
            "bz2",
            "--format",
            "ros2",
        ]
    )
    assert code == 6
    assert "a ROS2 bag takes compression none or zstd" in capsys.readouterr().err
    assert not (tmp_path / "survey").exists()


def test_help_shows_an_example(capsys: pytest.CaptureFixture[str]) -> None:
    assert _run(["simulate", "--help"]) == 0
    assert "lasermap simulate -o survey --preset sample" in capsys.readouterr().out


def test_navigation_truth_band_is_the_export_default() -> None:
    """gt_navigation shows the band export-map's navigation map shows by default."""
    from lasermap_cli.config.export import ExportConfig
    from lasermap_cli.simulate.write import NAVIGATION_BAND

    config = ExportConfig()
    assert (config.step_height, config.robot_height) == NAVIGATION_BAND
