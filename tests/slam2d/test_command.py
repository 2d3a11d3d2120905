"""``lasermap slam2d`` end to end on a simulated log written in tmp_path."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from lasermap_cli.cli import main
from lasermap_cli.io.grids import read_map_server
from lasermap_cli.io.trajectories import read_tum
from lasermap_cli.simulate import preset_config, simulate_survey, write_survey


def _tiny_log(folder: Path, **overrides: float) -> Path:
    """An 8 s tiny survey as MCAP (the 3D scanner reduced to a token: slam2d does not read it)."""
    survey = simulate_survey(
        preset_config(
            "tiny",
            duration=8.0,
            seed=1,
            scanner_slice_rate=2.0,
            scanner_beams=2,
            occupancy_scan_step=20,
            **overrides,
        )
    )
    return write_survey(survey, folder, fmt="mcap")


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _tiny_log(tmp_path_factory.mktemp("survey"))


def _run(argv: list[str]) -> int:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    return int(exc.value.code or 0)


def test_slam2d_writes_trajectory_map_png_and_report(
    log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert _run(["slam2d", str(log), "-o", str(out)]) == 0
    assert "slam2d:" in capsys.readouterr().out
    for name in ("trajectory_2d.tum", "map_2d.pgm", "map_2d.yaml", "map_2d.png", "report.json"):
        assert (out / name).is_file(), name
    est = read_tum(out / "trajectory_2d.tum")
    gt = read_tum(log.parent / "gt_trajectory.tum")
    T = gt.interpolate_matrices(est.times, extrapolate=True)
    err = est.translations[:, :2] - T[:, :2, 3]
    assert float(np.sqrt(np.mean(np.sum(err**2, axis=1)))) < 0.05
    yaw_gt = np.arctan2(T[:, 1, 0], T[:, 0, 0])
    dyaw = np.mod(est.rotations.as_euler("xyz")[:, 2] - yaw_gt + math.pi, 2 * math.pi) - math.pi
    assert math.degrees(float(np.sqrt(np.mean(dyaw**2)))) < 0.5
    assert np.all(est.translations[:, 2] == 0.0)
    grid = read_map_server(out / "map_2d.yaml")
    assert grid.occupied.sum() > 100 and grid.free.sum() > 10 * grid.occupied.sum()
    section = json.loads((out / "report.json").read_text())["slam2d"]
    assert section["scans"] == len(est) and section["matched"] == section["scans"]
    for key in ("failed", "loop_closures", "wall_s", "scans_per_s", "peak_rss_mb"):
        assert key in section
    for run in section["weakly_observed"]:
        assert run["end"] - run["start"] >= 1.0 and run["weakest_returns"] < 10.0
    assert section["weakly_observed_s"] == pytest.approx(
        sum(r["end"] - r["start"] for r in section["weakly_observed"]), abs=1e-3
    )


def test_config_and_rig_options(log: Path, tmp_path: Path) -> None:
    cfg = tmp_path / "slam.yaml"
    cfg.write_text("loop_closure: false\ncell_size: 0.04\ntruncation: 0.12\n")
    rig = tmp_path / "rig.yaml"
    gt_rig = yaml.safe_load((log.parent / "gt_rig.yaml").read_text())
    rig.write_text(yaml.safe_dump(gt_rig))
    out = tmp_path / "out"
    args = ["slam2d", str(log), "-o", str(out), "--config", str(cfg), "--rig", str(rig)]
    assert _run([*args, "--profiler-topic", "/profiler/scan"]) == 0
    assert json.loads((out / "report.json").read_text())["slam2d"]["loop_closures"] == 0


def test_unknown_topic_and_bad_config_are_one_line_errors(
    log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    code = _run(["slam2d", str(log), "-o", str(out), "--profiler-topic", "/nope"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("lasermap: error:") and "/nope" in err
    bad = tmp_path / "bad.yaml"
    bad.write_text("ransac: sometimes\n")
    code = _run(["slam2d", str(log), "-o", str(out), "--config", str(bad)])
    err = capsys.readouterr().err
    assert code == 3 and "bad.yaml:1: 'ransac'" in err
    assert not (out / "trajectory_2d.tum").exists()


@pytest.fixture(scope="module")
def odometry_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _tiny_log(tmp_path_factory.mktemp("odometry"), odometry_rate=50.0)


def test_wheel_odometry_in_the_log_is_the_motion_prior(
    odometry_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert _run(["slam2d", str(odometry_log), "-o", str(out)]) == 0
    section = json.loads((out / "report.json").read_text())["slam2d"]
    assert section["odometry"] == {"source": "/odom", "scans": section["scans"] - 1}
    est = read_tum(out / "trajectory_2d.tum")
    T = read_tum(odometry_log.parent / "gt_trajectory.tum").interpolate_matrices(
        est.times, extrapolate=True
    )
    err = est.translations[:, :2] - T[:, :2, 3]
    assert float(np.sqrt(np.mean(np.sum(err**2, axis=1)))) < 0.05
    # turned off by the config; a topic of the wrong type is a one-line error
    cfg = tmp_path / "no_odometry.yaml"
    cfg.write_text("use_odometry: false\n")
    assert _run(["slam2d", str(odometry_log), "-o", str(out), "--config", str(cfg)]) == 0
    section = json.loads((out / "report.json").read_text())["slam2d"]
    assert section["odometry"] == {"source": None, "scans": 0}
    capsys.readouterr()
    code = _run(
        [
            "slam2d",
            str(odometry_log),
            "-o",
            str(tmp_path / "x"),
            "--odometry-topic",
            "/profiler/scan",
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("lasermap: error:") and "nav_msgs/msg/Odometry" in err
    assert "\n" not in err.strip()
