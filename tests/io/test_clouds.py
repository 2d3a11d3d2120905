"""Cloud files: round trips through laspy / open3d / pye57, chunking, scaling, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import laspy
import numpy as np
import pytest

from lasermap_cli.cloud import Cloud
from lasermap_cli.errors import ExportError, InputError
from lasermap_cli.io.clouds import (
    CLOUD_FORMATS,
    LAS_SCALE,
    las_intensity_scale,
    read_cloud,
    read_cloud_fields,
    write_cloud,
)

ALL_FIELDS = ("intensity", "time", "slice", "beam")


def make_cloud(n: int = 5000, *, offset: float = 0.0, seed: int = 0, slices: int = 50) -> Cloud:
    rng = np.random.default_rng(seed)
    xyz = rng.uniform(-20.0, 20.0, (n, 3)) + offset
    xyz[:, 2] *= 0.1
    time = 1_700_000_000.0 + np.sort(rng.uniform(0.0, 30.0, n))
    intensity = rng.uniform(0.0, 1.0, n).astype(np.float32)
    slice_index = np.sort(rng.integers(0, slices, n)).astype(np.int64)
    beam = rng.integers(0, 700, n).astype(np.int32)
    return Cloud(xyz, time, intensity, slice_index, beam)


@pytest.fixture(scope="module")
def cloud() -> Cloud:
    return make_cloud()


@pytest.mark.parametrize("fmt", CLOUD_FORMATS)
def test_round_trip_every_format(tmp_path: Path, cloud: Cloud, fmt: str) -> None:
    path = write_cloud(tmp_path / f"c.{fmt}", cloud, fields=ALL_FIELDS, chunk_points=1234)
    back = read_cloud(path)
    # LAS: half the 0.1 mm scale; PCD: float32 xyz below 1024 m (< 0.031 mm); others exact
    tol = {"las": LAS_SCALE / 2 + 1e-9, "laz": LAS_SCALE / 2 + 1e-9, "pcd": 3.1e-5}.get(fmt, 0.0)
    assert len(back) == len(cloud)
    assert np.abs(back.xyz - cloud.xyz).max() <= tol
    assert np.array_equal(back.time, cloud.time)  # float64 everywhere: exact
    i_tol = 0.5 / las_intensity_scale(cloud.intensity) + 1e-6 if fmt in ("las", "laz") else 0.0
    assert np.abs(back.intensity - cloud.intensity).max() <= i_tol
    assert np.array_equal(back.slice_index, cloud.slice_index)
    assert np.array_equal(back.beam_index, cloud.beam_index)
    assert not list(tmp_path.glob(".*tmp*")), "temporary files left behind"


@pytest.mark.parametrize("fmt", ["las", "laz"])
def test_las_read_by_laspy(tmp_path: Path, cloud: Cloud, fmt: str) -> None:
    path = write_cloud(tmp_path / f"c.{fmt}", cloud)
    las = laspy.read(path)
    assert str(las.header.version) == "1.4"
    assert las.header.point_format.id == 6
    assert np.allclose(las.header.scales, LAS_SCALE)
    assert np.array_equal(las.header.offsets, np.floor(cloud.xyz.min(axis=0)))
    xyz = np.column_stack([las.x, las.y, las.z])
    assert np.abs(xyz - cloud.xyz).max() <= LAS_SCALE / 2 + 1e-9
    assert np.array_equal(np.asarray(las.gps_time), cloud.time)
    assert np.array_equal(np.asarray(las.point_source_id), cloud.slice_index % 65536)
    vlr = next(v for v in las.header.vlrs if v.user_id == "lasermap")
    meta = json.loads(bytes(vlr.record_data).decode())
    scale = meta["intensity_scale"]
    assert scale == pytest.approx(65535.0 / float(cloud.intensity.max()))
    assert np.abs(np.asarray(las.intensity) / scale - cloud.intensity).max() <= 0.5 / scale + 1e-6
    assert las.header.point_count == len(cloud)
    assert np.allclose(las.header.mins, cloud.xyz.min(axis=0), atol=LAS_SCALE)


def test_chunked_las_equals_single_chunk(tmp_path: Path, cloud: Cloud) -> None:
    a = write_cloud(tmp_path / "a.las", cloud, chunk_points=777)
    b = write_cloud(tmp_path / "b.las", cloud, chunk_points=10**7)
    la, lb = laspy.read(a), laspy.read(b)
    assert np.array_equal(la.points.array, lb.points.array)


def test_slice_index_beyond_point_source_range(tmp_path: Path) -> None:
    c = make_cloud(2000, slices=10)
    c = Cloud(c.xyz, c.time, c.intensity, c.slice_index + 70_000, c.beam_index)
    back = read_cloud(write_cloud(tmp_path / "w.laz", c))
    assert np.array_equal(back.slice_index, c.slice_index)  # kept in an extra-bytes dimension
    las = laspy.read(tmp_path / "w.laz")
    assert np.array_equal(np.asarray(las.point_source_id), c.slice_index % 65536)


def test_integer_intensity_stored_unscaled(tmp_path: Path) -> None:
    c = make_cloud(500)
    ints = np.arange(500, dtype=np.float32) * 100
    c = Cloud(c.xyz, c.time, ints, c.slice_index, c.beam_index)
    assert las_intensity_scale(ints) == 1.0
    path = write_cloud(tmp_path / "i.las", c)
    assert np.array_equal(np.asarray(laspy.read(path).intensity), ints.astype(np.uint16))
    assert np.array_equal(read_cloud(path).intensity, ints)


@pytest.mark.parametrize("fmt", ["ply", "pcd"])
def test_open3d_reads_ply_and_pcd(tmp_path: Path, cloud: Cloud, fmt: str) -> None:
    import open3d as o3d

    path = write_cloud(tmp_path / f"c.{fmt}", cloud, fields=ALL_FIELDS)
    t = o3d.t.io.read_point_cloud(str(path))
    assert np.abs(t.point.positions.numpy() - cloud.xyz).max() < 1e-4
    assert np.array_equal(t.point["time"].numpy()[:, 0], cloud.time)
    assert np.array_equal(t.point["intensity"].numpy()[:, 0], cloud.intensity)
    assert np.array_equal(t.point["slice"].numpy()[:, 0], cloud.slice_index)
    assert np.array_equal(t.point["beam"].numpy()[:, 0], cloud.beam_index)
    legacy = o3d.io.read_point_cloud(str(path))  # the legacy reader: xyz only
    assert np.abs(np.asarray(legacy.points) - cloud.xyz).max() < 1e-4


def test_pcd_far_from_origin_keeps_double_precision(tmp_path: Path) -> None:
    import open3d as o3d

    c = make_cloud(300, offset=500_000.0)
    path = write_cloud(tmp_path / "far.pcd", c)
    assert b"SIZE 8 8 8" in path.read_bytes()[:400]
    t = o3d.t.io.read_point_cloud(str(path))
    assert np.abs(t.point.positions.numpy() - c.xyz).max() < 1e-9
    assert np.abs(read_cloud(path).xyz - c.xyz).max() == 0.0


def test_e57_read_by_pye57(tmp_path: Path, cloud: Cloud) -> None:
    import pye57

    path = write_cloud(tmp_path / "c.e57", cloud, fields=ALL_FIELDS)
    e57 = pye57.E57(str(path))
    try:
        assert e57.scan_count == 1
        header = e57.get_header(0)
        assert header.point_count == len(cloud)
        assert "timeStamp" in header.point_fields
        raw = e57.read_scan_raw(0, ignore_unsupported_fields=True)  # pye57 has no timeStamp
    finally:
        e57.close()
    xyz = np.column_stack([raw["cartesianX"], raw["cartesianY"], raw["cartesianZ"]])
    assert np.abs(xyz - cloud.xyz).max() < 1e-9  # double precision, unlike pye57's own writer
    assert np.array_equal(raw["intensity"], cloud.intensity)
    assert np.array_equal(raw["columnIndex"].astype(np.int64), cloud.slice_index)
    assert np.array_equal(raw["rowIndex"].astype(np.int64), cloud.beam_index)


def test_ascii_ply_and_pcd_are_read(tmp_path: Path) -> None:
    ply = tmp_path / "a.ply"
    ply.write_text(
        "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
        "property float z\nproperty double time\nend_header\n1 2 3 10.5\n4 5 6 11.5\n"
    )
    c = read_cloud(ply)
    assert np.allclose(c.xyz, [[1, 2, 3], [4, 5, 6]]) and np.allclose(c.time, [10.5, 11.5])
    pcd = tmp_path / "a.pcd"
    pcd.write_text(
        "VERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
        "WIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n1 2 3 7\n4 5 6 8\n"
    )
    c = read_cloud(pcd)
    assert np.allclose(c.xyz, [[1, 2, 3], [4, 5, 6]]) and np.allclose(c.intensity, [7, 8])


def test_open3d_written_files_are_read(tmp_path: Path) -> None:
    import open3d as o3d

    xyz = np.random.default_rng(3).uniform(0, 1, (100, 3))
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    for name, kwargs in (("o.ply", {}), ("o.pcd", {}), ("oc.pcd", {"compressed": True})):
        o3d.io.write_point_cloud(str(tmp_path / name), pcd, **kwargs)
        assert np.abs(read_cloud(tmp_path / name).xyz - xyz).max() < 1e-6, name


def test_extras_carried_across_formats(tmp_path: Path) -> None:
    c = make_cloud(400)
    rgb = np.random.default_rng(1).integers(0, 255, (3, 400)).astype(np.uint16)
    extras = {
        "red": rgb[0],
        "green": rgb[1],
        "blue": rgb[2],
        "classification": np.full(400, 2, np.uint8),
    }
    for fmt in ("laz", "ply", "pcd"):
        _back, ex = read_cloud_fields(write_cloud(tmp_path / f"x.{fmt}", c, extras=extras))
        for key, values in extras.items():
            assert np.array_equal(ex[key], values), (fmt, key)
    las = laspy.read(tmp_path / "x.laz")
    assert las.header.point_format.id == 7  # point format 6 + RGB
    _, ex = read_cloud_fields(write_cloud(tmp_path / "x.e57", c, extras=extras))
    assert np.array_equal(ex["red"], rgb[0].astype(np.uint8))


# ---------------------------------------------------------------------------------------------
# bad input


def test_empty_cloud_is_an_export_error(tmp_path: Path) -> None:
    with pytest.raises(ExportError, match="the cloud is empty"):
        write_cloud(tmp_path / "e.laz", Cloud.empty())
    assert not (tmp_path / "e.laz").exists()


def test_nan_points_are_an_export_error(tmp_path: Path) -> None:
    c = make_cloud(100)
    xyz = c.xyz.copy()
    xyz[7, 1] = np.nan
    with pytest.raises(
        ExportError, match=r"1 point\(s\) with NaN or infinite coordinates \(first at index 7\)"
    ):
        write_cloud(
            tmp_path / "n.ply", Cloud(xyz, c.time, c.intensity, c.slice_index, c.beam_index)
        )


def test_unknown_format_and_field(tmp_path: Path, cloud: Cloud) -> None:
    with pytest.raises(ExportError, match=r"unknown cloud format '\.xyz' \(known: \.laz"):
        write_cloud(tmp_path / "c.xyz", cloud)
    with pytest.raises(ExportError, match="unknown cloud field"):
        write_cloud(tmp_path / "c.laz", cloud, fields=("colour",))
    with pytest.raises(InputError, match="unknown cloud format"):
        (tmp_path / "c.txt").write_text("1 2 3\n")
        read_cloud(tmp_path / "c.txt")


def test_unwritable_path(tmp_path: Path, cloud: Cloud) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ExportError, match="cannot write"):
        write_cloud(blocker / "sub" / "c.laz", cloud)


@pytest.mark.parametrize("fmt", CLOUD_FORMATS)
def test_failed_export_keeps_existing_file(tmp_path: Path, cloud: Cloud, fmt: str) -> None:
    target = tmp_path / f"keep.{fmt}"
    target.write_bytes(b"previous content")
    bad = Cloud(
        np.full((10, 3), np.nan),
        np.zeros(10),
        np.zeros(10, np.float32),
        np.zeros(10, np.int64),
        np.zeros(10, np.int32),
    )
    with pytest.raises(ExportError):
        write_cloud(target, bad)
    # a failure in the middle of writing (a progress callback that raises) also keeps the file

    def boom(n: int) -> None:
        raise RuntimeError("disk full")

    with pytest.raises(ExportError, match="disk full"):
        write_cloud(target, cloud, chunk_points=1000, progress=boom)
    assert target.read_bytes() == b"previous content"
    assert sorted(p.name for p in tmp_path.iterdir()) == [target.name]


def test_missing_and_corrupt_input(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="cloud file not found"):
        read_cloud(tmp_path / "none.laz")
    (tmp_path / "bad.laz").write_bytes(b"not a las file at all")
    with pytest.raises(InputError, match=r"bad\.laz: not a readable LAZ cloud"):
        read_cloud(tmp_path / "bad.laz")
    (tmp_path / "bad.ply").write_bytes(
        b"ply\nformat binary_little_endian 1.0\nelement vertex 10\n"
        b"property double x\nproperty double y\nproperty double z\n"
        b"end_header\n" + b"\0" * 16
    )
    with pytest.raises(InputError, match=r"truncated PLY \(0 of 10 vertices\)"):
        read_cloud(tmp_path / "bad.ply")


@pytest.mark.parametrize("fmt", CLOUD_FORMATS)
def test_streaming_writer_matches_write_cloud(tmp_path: Path, cloud: Cloud, fmt: str) -> None:
    import open3d as o3d

    from lasermap_cli.io.clouds import CloudWriter

    path = tmp_path / f"s.{fmt}"
    with CloudWriter(path, fields=ALL_FIELDS) as writer:
        for start in range(0, len(cloud), 1700):
            writer.write(cloud.select(np.arange(start, min(start + 1700, len(cloud)))))
    back = read_cloud(path)
    tol = {"las": LAS_SCALE / 2 + 1e-9, "laz": LAS_SCALE / 2 + 1e-9, "pcd": 3.1e-5}.get(fmt, 0.0)
    assert len(back) == len(cloud) and np.abs(back.xyz - cloud.xyz).max() <= tol
    assert np.array_equal(back.time, cloud.time)
    assert np.array_equal(back.slice_index, cloud.slice_index)
    if fmt in ("ply", "pcd"):
        assert len(o3d.t.io.read_point_cloud(str(path)).point.positions) == len(cloud)
    with pytest.raises(ExportError, match="the cloud is empty"), CloudWriter(tmp_path / f"e.{fmt}"):
        pass
    assert not (tmp_path / f"e.{fmt}").exists()
