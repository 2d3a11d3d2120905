"""Surfel PLY: the round trip, open3d reading it, and files that are not surfel maps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lasermap_cli.cloud import Cloud
from lasermap_cli.errors import ExportError, InputError
from lasermap_cli.io.clouds import write_cloud
from lasermap_cli.io.surfels import SURFEL_PROPERTIES, read_surfels, write_surfels
from lasermap_cli.surfels import SurfelMap


def f32(values: np.ndarray) -> np.ndarray:
    return values.astype(np.float32).astype(np.float64)


def test_round_trip(room_surfels: SurfelMap, tmp_path: Path) -> None:
    path = write_surfels(tmp_path / "surfels.ply", room_surfels)
    back = read_surfels(path)
    assert back.voxel_size == room_surfels.voxel_size
    assert len(back) == len(room_surfels)
    np.testing.assert_array_equal(back.mean, room_surfels.mean)  # double
    np.testing.assert_array_equal(back.index, room_surfels.index)
    np.testing.assert_array_equal(back.count, room_surfels.count)
    np.testing.assert_array_equal(back.view_mask, room_surfels.view_mask)
    np.testing.assert_array_equal(back.normal, f32(room_surfels.normal))
    np.testing.assert_array_equal(back.covariance, f32(room_surfels.covariance))
    np.testing.assert_array_equal(back.planarity, f32(room_surfels.planarity))
    header = path.read_bytes()[:2000].split(b"end_header")[0].decode()
    assert "format binary_little_endian 1.0" in header
    assert f"element vertex {len(room_surfels)}" in header
    for name, _ in SURFEL_PROPERTIES:
        assert f" {name}\n" in header


def test_open3d_reads_points_and_normals(room_surfels: SurfelMap, tmp_path: Path) -> None:
    import open3d as o3d

    path = write_surfels(tmp_path / "surfels.ply", room_surfels)
    cloud = o3d.io.read_point_cloud(str(path))
    assert cloud.has_normals()
    np.testing.assert_allclose(np.asarray(cloud.points), room_surfels.mean, atol=1e-9)
    np.testing.assert_allclose(np.asarray(cloud.normals), room_surfels.normal, atol=1e-6)


def test_not_a_surfel_map(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="surfel map not found"):
        read_surfels(tmp_path / "missing.ply")
    plain = write_cloud(tmp_path / "plain.ply", Cloud.from_xyz(np.zeros((4, 3))))
    with pytest.raises(InputError, match="not a surfel map"):
        read_surfels(plain)
    (tmp_path / "junk.ply").write_bytes(b"not a ply at all\n")
    with pytest.raises(InputError, match="not a PLY file"):
        read_surfels(tmp_path / "junk.ply")


def test_truncated_file(room_surfels: SurfelMap, tmp_path: Path) -> None:
    path = write_surfels(tmp_path / "surfels.ply", room_surfels)
    path.write_bytes(path.read_bytes()[:-100])
    with pytest.raises(InputError, match="truncated"):
        read_surfels(path)


def test_write_refuses_an_empty_map_and_a_folder(room_surfels: SurfelMap, tmp_path: Path) -> None:
    empty = SurfelMap(
        0.1,
        np.zeros((0, 3), np.int64),
        np.zeros((0, 3)),
        np.zeros((0, 6)),
        np.zeros((0, 3)),
        np.zeros(0),
        np.zeros(0, np.int64),
        np.zeros(0, np.uint32),
    )
    with pytest.raises(ExportError, match="no surfels"):
        write_surfels(tmp_path / "empty.ply", empty)
    with pytest.raises(ExportError, match="folder"):
        write_surfels(tmp_path, room_surfels)
    assert not list(tmp_path.glob(".*tmp*"))  # nothing half-written left behind
