"""Rig files are validated: a typo, a wrong type or a wrong length is one line naming the file,
the line and the key, with the configuration error's exit code (3)."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lasermap_cli.errors import ConfigError
from lasermap_cli.io.rig import read_rig, write_rig

SAMPLE = Path(__file__).resolve().parents[2] / "sample_data" / "survey.bag"

BAD_RIGS = [
    (
        "sensors:\n  scanner:\n    frame: velodyne\n    translaton: [0, 0, 1]\n",
        r"rig\.yaml:4: unknown key 'sensors\.scanner\.translaton' \(known: .*translation",
    ),
    (
        "sensors:\n  scanner:\n    frame: velodyne\n    tme_offset: 0.1\n",
        r"rig\.yaml:4: unknown key 'sensors\.scanner\.tme_offset'",
    ),
    ("sensor:\n  scanner:\n    frame: velodyne\n", r"rig\.yaml:1: unknown key 'sensor'"),
    (
        "sensors:\n  scanner:\n    frame: velodyne\n    rotation_rpy_deg: [0, 0, 1, 2]\n",
        r"rig\.yaml:4: 'sensors\.scanner\.rotation_rpy_deg': expected three numbers, got 4",
    ),
    (
        "sensors:\n  scanner:\n    frame: velodyne\n    time_offset: soon\n",
        r"rig\.yaml:4: 'sensors\.scanner\.time_offset': .*valid number",
    ),
    ("sensors:\n  lidar:\n    frame: velodyne\n", r"rig\.yaml:2: unknown sensor role 'lidar'"),
    (
        "carrier_lean_deg: 45\nsensors: {}\n",
        r"rig\.yaml:1: 'carrier_lean_deg': .*less than or equal to 10",
    ),
    (
        "sensors:\n  actuated:\n    frame: rot_base\n    joint_axis: [0, 0, 0]\n",
        r"rig\.yaml:2: sensors\.actuated: joint_axis must not be zero",
    ),
    (
        "sensors:\n  actuated:\n    frame: rot_base\n    motion: spin\n",
        r"rig\.yaml:4: 'sensors\.actuated\.motion': .*'auto', 'tf' or 'joint'",
    ),
]


@pytest.mark.parametrize(("text", "message"), BAD_RIGS)
def test_bad_rig_files_name_file_line_and_key(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "rig.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as caught:
        read_rig(path)
    assert "\n" not in str(caught.value)


def test_the_carrier_lean_round_trips_and_is_left_out_when_zero(tmp_path: Path) -> None:
    path = tmp_path / "rig.yaml"
    path.write_text("carrier_lean_deg: 0.75\nsensors:\n  scanner:\n    frame: velodyne\n")
    rig = read_rig(path)
    assert rig.carrier_lean_deg == 0.75
    write_rig(tmp_path / "again.yaml", rig)
    assert read_rig(tmp_path / "again.yaml") == rig
    write_rig(tmp_path / "level.yaml", replace(rig, carrier_lean_deg=0.0))
    assert "carrier_lean_deg" not in (tmp_path / "level.yaml").read_text()


def test_actuated_entry_round_trips(tmp_path: Path) -> None:
    path = tmp_path / "rig.yaml"
    path.write_text(
        "base_frame: base_link\n"
        "sensors:\n"
        "  actuated:\n"
        "    frame: rot_base\n"
        "    topic: /scan\n"
        "    translation: [0.1, 0, 0.3]\n"
        "    moving_frame: rot_head\n"
        "    laser_frame: hokuyo\n"
        "    laser_translation: [0.02, 0, 0.03]\n"
        "    laser_rotation_rpy_deg: [0, 0, 90]\n"
        "    motion: joint\n"
        "    joint: laser_rotation\n"
        "    joint_axis: [0, 0, 2]\n"
        "    calibrate: [laser]\n"
    )
    rig = read_rig(path)
    actuation = rig.sensor("actuated").actuation
    assert actuation is not None
    assert actuation.joint == "laser_rotation" and actuation.joint_axis == (0.0, 0.0, 1.0)
    assert actuation.calibrate == ("laser",)
    expected = np.eye(4)
    expected[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    expected[:3, 3] = [0.02, 0, 0.03]
    assert np.allclose(actuation.T_moving_laser, expected, atol=1e-12)
    again = read_rig(write_rig(tmp_path / "again.yaml", rig))
    assert again == rig


@pytest.mark.skipif(not SAMPLE.is_file(), reason="sample_data/survey.bag is not in this checkout")
def test_a_bad_rig_stops_the_run_with_exit_code_3(tmp_path: Path) -> None:
    rig = tmp_path / "rig.yaml"
    rig.write_text(BAD_RIGS[0][0])
    out = tmp_path / "out"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "lasermap_cli",
            "run",
            str(SAMPLE),
            "-o",
            str(out),
            "--rig",
            str(rig),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 3, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "translaton" in lines[0] and "Traceback" not in done.stderr
    assert not (out / "trajectory_2d.tum").exists()
