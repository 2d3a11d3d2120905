"""The scanner's clock offset and the walking carrier's lean, calibrated on surveys the
simulator builds with them (`--scanner-clock-offset`; its walker leans 0.8° into the walk)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lasermap_cli.config.base import load_config
from lasermap_cli.config.calibrate import CalibrateConfig
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.rig import read_rig
from lasermap_cli.io.trajectories import write_tum
from lasermap_cli.semirigid.gait import gait_strength, with_carrier_lean
from lasermap_cli.simulate import preset_config, simulate_survey, write_survey
from lasermap_cli.stages.calibrate import calibrate


def _planar(trajectory: Trajectory) -> Trajectory:
    """What a planar SLAM sees of a walk: x, y and heading, no sway, nod or lean."""
    yaw = trajectory.rotations.as_euler("ZYX")[:, 0]
    xyz = trajectory.translations.copy()
    xyz[:, 2] = np.median(xyz[:, 2])
    return Trajectory(trajectory.times, Rotation.from_euler("z", yaw[:, None]), xyz)


def _survey(root: Path, **overrides: float) -> tuple[Path, Path, Path]:
    """A light survey (the tiny preset's scanner, no people), its planar trajectory and truth."""
    config = preset_config("tiny", people=0, **overrides)
    survey = simulate_survey(config)
    log = write_survey(survey, root, fmt="bag")
    planar = write_tum(root / "planar.tum", _planar(survey.gt_trajectory))
    return log, planar, root / "gt_rig.yaml"


@pytest.mark.parametrize(("seed", "offset"), [(2, -0.03), (5, 0.02)])
def test_the_scanner_clock_offset_is_found_within_a_millisecond(
    seed: int, offset: float, tmp_path: Path
) -> None:
    log, _, truth = _survey(tmp_path / "log", seed=seed, duration=30.0, scanner_clock_offset=offset)
    rig = tmp_path / "out" / "rig.yaml"
    params = ["x", "y", "roll", "pitch", "yaw", "time_offset"]
    calibrate(
        log,
        tmp_path / "log" / "gt_trajectory.tum",
        rig,
        load_config(CalibrateConfig, parameters=params),
    )
    found, true = read_rig(rig).sensor("scanner"), read_rig(truth).sensor("scanner")
    assert true.time_offset == pytest.approx(-offset)
    assert found.time_offset == pytest.approx(true.time_offset, abs=1e-3)
    # the mount's yaw did not take up the turns' smear (it did when δ joined after it: 1.1°)
    assert found.rotation_rpy_deg[2] == pytest.approx(true.rotation_rpy_deg[2], abs=0.15)


def test_the_lean_is_told_from_the_mount_pitch_by_the_standing_stretches(tmp_path: Path) -> None:
    # 4 s standing at each end: the entropy sees the walk's lean against the stand
    log, planar, truth = _survey(tmp_path / "log", seed=3, duration=22.0, stand_time=4.0)
    pitch_true = read_rig(truth).sensor("scanner").rotation_rpy_deg[1]
    error = {}
    for name, extra in (("plain", []), ("lean", ["lean"])):
        rig = tmp_path / name / "rig.yaml"
        params = ["x", "y", "roll", "pitch", "yaw", *extra]
        section = calibrate(log, planar, rig, load_config(CalibrateConfig, parameters=params))
        error[name] = abs(read_rig(rig).sensor("scanner").rotation_rpy_deg[1] - pitch_true)
        if extra:
            assert section["carrier"]["lean"] == "estimated"
            assert 0.5 < read_rig(rig).carrier_lean_deg < 1.2  # the walker's 0.8° at cruise
    # without the lean the mount's pitch takes it up; with it, the pitch is the mount's
    assert error["lean"] < 0.15 and error["plain"] > error["lean"] + 0.2, error


def test_a_survey_that_hardly_stands_holds_the_lean(tmp_path: Path) -> None:
    log, planar, _ = _survey(tmp_path / "log", seed=6, duration=30.0, stand_time=1.0)
    rig = tmp_path / "out" / "rig.yaml"
    params = ["x", "y", "roll", "pitch", "yaw", "lean"]
    config = load_config(CalibrateConfig, parameters=params, profiler=True)
    section = calibrate(log, planar, rig, config)
    assert "lean" in section["held_at_prior"] and section["carrier"]["lean"] == "held"
    # the profiler's fit (asked for) ran and reports how well the survey shows each parameter
    profiler = section["profiler"]
    assert profiler["topic"] == "/profiler/scan" and profiler["pairs"] > 1000
    assert set(profiler["standard_error"]) == {"roll", "pitch", "z"}
    assert section["carrier"]["standing_share"] < 0.1
    assert read_rig(rig).carrier_lean_deg == 0.0


def test_with_carrier_lean_pitches_the_walk_and_leaves_the_stand() -> None:
    t = np.linspace(0.0, 20.0, 801)
    x = np.clip(t - 5.0, 0.0, 10.0)  # stands 5 s, walks 1 m/s for 10 s, stands 5 s
    trajectory = Trajectory(t, Rotation.identity(len(t)), np.column_stack([x, 0 * t, 0 * t]))
    leaned = with_carrier_lean(trajectory, 1.0)
    pitch = np.degrees(leaned.rotations.as_euler("ZYX")[:, 1])
    strength = gait_strength(t, trajectory.translations)
    assert np.allclose(pitch, strength, atol=1e-9)
    assert abs(pitch[t < 3.0]).max() < 1e-6 and pitch[(t > 8) & (t < 12)].min() > 0.95
    assert np.array_equal(leaned.translations, trajectory.translations)
    assert with_carrier_lean(trajectory, 0.0) is trajectory
