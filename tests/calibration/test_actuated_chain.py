"""An actuated lidar as real rigs log it — ROS 2 sqlite3 bag, the motor on a dynamic /tf link in
the middle of a static chain (base_link → rot_base → rot_head → hokuyo, the laser yawed and
offset on the head), and/or its angle on /joint_states under a joint name of the rig's own — is
resolved without a rig file, calibrated, and unwound as crisply as with the true rig.

The mount's height above the base is unobservable from the cloud alone (shifting the whole cloud
up or down keeps it as crisp), so the accuracy is measured after removing the mean displacement
between the calibrated cloud and the true rig's cloud (the same points, in the same order).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from lasermap_cli.config.base import load_config
from lasermap_cli.config.calibrate import CalibrateConfig
from lasermap_cli.config.unwind import UnwindConfig
from lasermap_cli.io.clouds import read_cloud
from lasermap_cli.io.logs import open_log
from lasermap_cli.io.sensors import JointMotion, SensorOptions, TfMotion, resolve_sensors
from lasermap_cli.simulate import preset_config, simulate_survey, write_survey
from lasermap_cli.stages.calibrate import calibrate
from lasermap_cli.stages.unwind import unwind
from tests.scene_mesh import mesh_distance

JOINT = "laser_rotation"  # not the simulator's default name
#: seconds of survey: the mount's yaw is weakly observed in shorter walks of the tiny scene
#: (14 s: 1.0-1.7x the truth's RMS over seeds 2-4; 28 s: within 1.3x)
DURATION = 28.0


def _survey(angle_on: str, seed: int, root: Path) -> tuple[Any, Path]:
    config = preset_config(
        "tiny",
        seed=seed,
        variant="actuated",
        duration=DURATION,
        actuated_beams=271,
        people=0,
        actuated_frames="chain",
        actuated_angle_on=angle_on,
        actuated_joint=JOINT,
    )
    survey = simulate_survey(config)
    return survey, write_survey(survey, root, fmt="ros2", storage="sqlite3")


def _inlier_rms(survey: Any, xyz: np.ndarray) -> float:
    d = mesh_distance(survey.scene)(xyz)
    inliers = d < 0.10
    assert inliers.mean() > 0.95
    return float(np.sqrt(np.mean(d[inliers] ** 2)))


@pytest.mark.parametrize(("angle_on", "seed"), [("tf", 2), ("joint", 3), ("both", 4)])
def test_actuated_chain_without_a_rig_file(angle_on: str, seed: int, tmp_path: Path) -> None:
    survey, log = _survey(angle_on, seed, tmp_path / "log")
    with open_log(log) as opened:
        sensors = resolve_sensors(opened, SensorOptions())
    scanner = sensors.require_scanner()
    assert sensors.require_profiler().topic == "/profiler/scan"
    assert scanner.role == "actuated" and scanner.kind == "laserscan"
    assert scanner.frame == "hokuyo" and scanner.mount.frame == "rot_base"
    if angle_on == "joint":  # no motor on /tf: the joint is found by name, its axis is not known
        assert isinstance(scanner.motion, JointMotion) and scanner.motion.joint == JOINT
        assert not scanner.axis_known
    else:  # the /tf link is used wherever it sits in the chain
        assert isinstance(scanner.motion, TfMotion) and scanner.axis_known
        assert "rot_base → rot_head" in scanner.motion.describe()
    if angle_on == "both":
        assert any("agree" in note for note in scanner.notes)
    truth_rig = survey.gt_rig.sensor("actuated").actuation
    assert truth_rig is not None and scanner.T_moving_laser is not None
    assert np.allclose(scanner.T_moving_laser, truth_rig.T_moving_laser, atol=1e-6)

    trajectory = tmp_path / "log" / "gt_trajectory.tum"
    rig = tmp_path / "out" / "rig.yaml"
    section = calibrate(log, trajectory, rig, load_config(CalibrateConfig))
    if angle_on == "joint":
        assert section["axis"]["detected"] == [1.0, 0.0, 0.0]
    clouds = {}
    for name, rig_file in (("calibrated", rig), ("truth", tmp_path / "log" / "gt_rig.yaml")):
        out = tmp_path / f"{name}.laz"
        unwind(log, trajectory, out, load_config(UnwindConfig), SensorOptions(rig=rig_file))
        clouds[name] = read_cloud(out)
    calibrated, truth = clouds["calibrated"], clouds["truth"]
    # the same returns (matched by slice and beam: a calibrated clock offset, when asked for,
    # moves one or two at the ends out of the motor's span), their times apart by that offset
    keys = [c.slice_index * 100_000 + c.beam_index for c in (calibrated, truth)]
    _, a, b = np.intersect1d(*keys, return_indices=True)
    assert len(a) > 0.999 * len(truth.time)
    assert np.abs(calibrated.time[a] - truth.time[b]).max() < 1e-3
    shift = (calibrated.xyz[a] - truth.xyz[b]).mean(axis=0)
    assert abs(shift[0]) < 0.01 and abs(shift[1]) < 0.01  # only the height is unobservable
    rms_calibrated = _inlier_rms(survey, calibrated.xyz - shift)
    rms_truth = _inlier_rms(survey, truth.xyz)
    assert rms_calibrated <= 1.5 * rms_truth, (rms_calibrated, rms_truth)
