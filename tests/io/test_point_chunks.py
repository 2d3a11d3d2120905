"""`read_point_chunks`: the same points and times as a whole read, in bounded chunks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lasermap_cli.cloud import Cloud
from lasermap_cli.errors import InputError
from lasermap_cli.geometry.origins import sensor_origins
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.clouds import read_cloud, read_point_chunks, write_cloud


@pytest.mark.parametrize("suffix", ["laz", "ply"])
def test_chunks_concatenate_to_the_cloud(tmp_path: Path, suffix: str) -> None:
    rng = np.random.default_rng(0)
    n = 10_007
    cloud = Cloud(
        rng.uniform(-5, 5, (n, 3)),
        1_700_000_000.0 + np.sort(rng.uniform(0, 10, n)),
        np.zeros(n, np.float32),
        np.zeros(n, np.int64),
        np.zeros(n, np.int32),
    )
    path = write_cloud(tmp_path / f"c.{suffix}", cloud)
    chunks = list(read_point_chunks(path, 3000))
    assert [len(xyz) for xyz, _ in chunks] == [3000, 3000, 3000, 1007]
    whole = read_cloud(path)
    np.testing.assert_array_equal(np.concatenate([x for x, _ in chunks]), whole.xyz)
    np.testing.assert_array_equal(np.concatenate([t for _, t in chunks]), whole.time)


def test_missing_and_broken_files(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not found"):
        list(read_point_chunks(tmp_path / "none.laz"))
    (tmp_path / "bad.laz").write_bytes(b"garbage")
    with pytest.raises(InputError, match="not a readable LAZ cloud"):
        list(read_point_chunks(tmp_path / "bad.laz"))


def test_sensor_origins_follow_the_trajectory() -> None:
    from scipy.spatial.transform import Rotation

    times = np.array([0.0, 10.0])
    trajectory = Trajectory(
        times, Rotation.from_euler("z", [[0.0], [90.0]], degrees=True), [[0, 0, 1], [10, 0, 1]]
    )
    T_base_sensor = np.eye(4)
    T_base_sensor[:3, 3] = (0.5, 0.0, 0.2)  # half a metre ahead, 20 cm up
    origins = sensor_origins(np.array([0.0, 10.0, 5.0]), trajectory, T_base_sensor)
    np.testing.assert_allclose(origins[0], [0.5, 0.0, 1.2], atol=0.005)  # 5 ms bins
    np.testing.assert_allclose(origins[1], [10.0, 0.5, 1.2], atol=0.005)  # turned left by 90°
    assert abs(origins[2, 0] - (5.0 + 0.5 * np.cos(np.radians(45)))) < 0.02  # 5 ms bins
    with pytest.raises(InputError, match="outside the trajectory"):
        sensor_origins(np.array([20.0, 30.0]), trajectory, T_base_sensor)
