"""Trajectory files, rig files and atomic writes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lasermap_cli.errors import ConfigError, InputError
from lasermap_cli.geometry import Trajectory
from lasermap_cli.io.atomic import atomic_dir, atomic_path, atomic_write_text
from lasermap_cli.io.rig import Rig, SensorMount, read_rig, write_rig
from lasermap_cli.io.trajectories import read_tum, write_kitti, write_tum


def sample_trajectory() -> Trajectory:
    times = 1.7e9 + np.linspace(0.0, 2.0, 21)
    rotations = Rotation.from_euler(
        "xyz", np.column_stack([np.zeros(21), np.zeros(21), np.linspace(0, 90, 21)]), degrees=True
    )
    return Trajectory(
        times, rotations, np.column_stack([times - times[0], np.zeros(21), np.ones(21)])
    )


def test_tum_round_trip_keeps_nanoseconds(tmp_path: Path) -> None:
    trajectory = sample_trajectory()
    path = write_tum(tmp_path / "t.tum", trajectory)
    again = read_tum(path)
    np.testing.assert_allclose(again.times, trajectory.times, atol=1e-9, rtol=0)
    np.testing.assert_allclose(again.translations, trajectory.translations, atol=1e-6)


def test_kitti_has_twelve_columns(tmp_path: Path) -> None:
    path = write_kitti(tmp_path / "t.kitti", sample_trajectory())
    table = np.loadtxt(path)
    assert table.shape == (21, 12)
    np.testing.assert_allclose(table[0, [0, 5, 10]], 1.0, atol=1e-9)


def test_tum_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not found"):
        read_tum(tmp_path / "missing.tum")
    bad = tmp_path / "bad.tum"
    bad.write_text("0 1 2 3\n")
    with pytest.raises(InputError, match="expected 8 columns"):
        read_tum(bad)
    unsorted = tmp_path / "unsorted.tum"
    unsorted.write_text("1 0 0 0 0 0 0 1\n0 0 0 0 0 0 0 1\n")
    with pytest.raises(InputError, match="not sorted"):
        read_tum(unsorted)


def test_rig_round_trip(tmp_path: Path) -> None:
    rig = Rig(
        sensors={
            "profiler": SensorMount(
                frame="profiler", topic="/profiler/scan", translation=(0.1, 0.0, 0.05)
            ),
            "scanner": SensorMount(
                frame="scanner",
                translation=(0.0, 0.0, 0.35),
                rotation_rpy_deg=(1.0, -2.0, 3.0),
                time_offset=0.01,
            ),
        }
    )
    again = read_rig(write_rig(tmp_path / "rig.yaml", rig, header="test rig"))
    assert again == rig
    np.testing.assert_allclose(
        again.sensor("scanner").T_base_sensor, rig.sensor("scanner").T_base_sensor
    )
    moved = rig.sensor("scanner").with_matrix(rig.sensor("scanner").T_base_sensor)
    np.testing.assert_allclose(moved.rotation_rpy_deg, (1.0, -2.0, 3.0), atol=1e-9)


def test_rig_errors(tmp_path: Path) -> None:
    path = tmp_path / "rig.yaml"
    path.write_text("sensors:\n  scanner:\n    frame: scanner\n    translation: [1, 2]\n")
    with pytest.raises(
        ConfigError,
        match=r"rig\.yaml:4: 'sensors\.scanner\.translation': expected three numbers, got 2",
    ):
        read_rig(path)
    with pytest.raises(ConfigError, match="rig has no sensor 'camera'"):
        Rig().sensor("camera")


def test_atomic_path_keeps_old_file_on_failure(tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    atomic_write_text(target, "old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("boom")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def test_atomic_dir_replaces_only_when_complete(tmp_path: Path) -> None:
    target = tmp_path / "bag"
    with atomic_dir(target) as tmp:
        (tmp / "a").write_text("1")
    with pytest.raises(RuntimeError), atomic_dir(target) as tmp:
        (tmp / "b").write_text("2")
        raise RuntimeError("boom")
    assert [p.name for p in target.iterdir()] == ["a"]
    with atomic_dir(target) as tmp:
        (tmp / "c").write_text("3")
    assert [p.name for p in target.iterdir()] == ["c"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]
