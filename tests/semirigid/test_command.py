"""``lasermap refine`` end to end on a tiny simulated log."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lasermap_cli.cli import main
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.trajectories import read_tum, write_tum
from lasermap_cli.simulate import preset_config, simulate_survey, write_survey


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    survey = simulate_survey(preset_config("tiny", seed=5))
    folder = tmp_path_factory.mktemp("refine")
    log = write_survey(survey, folder, "bag")
    gt = survey.gt_trajectory
    yaw = Rotation.from_matrix(gt.matrices()[:, :3, :3]).as_euler("ZYX")[:, 0]
    planar = Trajectory(
        gt.times,
        Rotation.from_euler("z", yaw[:, None]),
        np.column_stack([gt.translations[:, :2], np.full(len(gt), gt.translations[:, 2].mean())]),
    )
    tum = write_tum(folder / "planar.tum", planar)
    return log, tum, folder / "gt_rig.yaml"


def _run(argv: list[str]) -> int:
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    return int(exit_.value.code or 0)


@pytest.mark.slow
def test_refine_writes_trajectory_cloud_report_and_previews(
    tiny: tuple[Path, Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log, tum, rig = tiny
    out = tmp_path / "out"
    code = _run(["refine", str(log), "-t", str(tum), "--rig", str(rig), "-o", str(out)])
    assert code == 0, capsys.readouterr().err
    assert "refine:" in capsys.readouterr().out
    trajectory = read_tum(out / "trajectory.tum")
    report = json.loads((out / "report.json").read_text())["refine"]
    assert len(trajectory) >= report["slices"] > 100
    assert report["links"] > 0 and report["pairs"] > 0
    assert report["iterations"] and {"rms_m", "links", "pairs", "downweighted"} <= set(
        report["iterations"][0]
    )
    assert report["peak_rss_mb"] > 0 and report["wall_s"] > 0
    for name in ("cloud.laz", "refine_top.png", "refine_section.png"):
        assert (out / name).stat().st_size > 1000, name
    import laspy

    assert laspy.read(out / "cloud.laz").header.point_count > 0.9 * report["points"]


def test_refine_needs_a_trajectory_over_the_log(
    tiny: tuple[Path, Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log, tum, rig = tiny
    far = read_tum(tum)
    moved = write_tum(
        tmp_path / "late.tum", Trajectory(far.times + 1e4, far.rotations, far.translations)
    )
    code = _run(["refine", str(log), "-t", str(moved), "--rig", str(rig), "-o", str(tmp_path)])
    assert code == 5
    assert "fewer than two scanner slices lie within the trajectory" in capsys.readouterr().err


def test_refine_rejects_an_unknown_config_key(
    tiny: tuple[Path, Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log, tum, rig = tiny
    bad = tmp_path / "bad.yaml"
    bad.write_text("smooth_horizontal: 0.01\nsmoothness: 3\n")
    code = _run(
        [
            "refine",
            str(log),
            "-t",
            str(tum),
            "--rig",
            str(rig),
            "-o",
            str(tmp_path),
            "--config",
            str(bad),
        ]
    )
    assert code == 3
    assert "unknown parameter 'smoothness'" in capsys.readouterr().err
