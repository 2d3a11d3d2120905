"""Real LAS/LAZ captures (shared/data/laspy) through export-map: converted and read back intact."""

from __future__ import annotations

from pathlib import Path

import laspy
import numpy as np
import pytest

from lasermap_cli.io.clouds import read_cloud, read_cloud_fields
from tests.cli_runner import exit_code

REAL_FILES = ["autzen_trim.laz", "simple.las", "fullwave.laz", "vegetation_1_3.las"]


@pytest.fixture(scope="module")
def laspy_data() -> Path:
    # CI clones the repo with shared/ beside it: repo/../shared/data
    folder = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "laspy"
    if not folder.is_dir():
        pytest.skip(f"real LAS data not found at {folder.resolve()} (shared/data beside the repo)")
    return folder


@pytest.mark.parametrize("name", REAL_FILES)
@pytest.mark.parametrize("fmt", ["ply", "pcd", "e57", "laz"])
def test_real_file_converts_and_back(laspy_data: Path, tmp_path: Path, name: str, fmt: str) -> None:
    src = laspy_data / name
    las = laspy.read(src)
    out = tmp_path / f"{Path(name).stem}.{fmt}"
    assert exit_code(["-q", "export-map", str(src), "--format", fmt, "-o", str(out)]) == 0
    back, extras = read_cloud_fields(out)
    xyz = np.column_stack([las.x, las.y, las.z])
    scale = float(np.max(las.header.scales))
    assert len(back) == len(xyz)
    # coordinates within the source's own scale (LAZ output: also within our 0.1 mm)
    assert np.abs(back.xyz - xyz).max() <= scale / 2 + 1e-6
    assert np.array_equal(back.intensity, np.asarray(las.intensity, np.float32))
    assert np.array_equal(back.time, np.asarray(las.gps_time))
    assert np.array_equal(back.slice_index, np.asarray(las.point_source_id, np.int64))
    if "red" in las.point_format.dimension_names and fmt != "e57":
        assert np.array_equal(extras["red"], np.asarray(las.red))
    if fmt in ("ply", "pcd", "laz"):
        assert np.array_equal(extras["classification"], np.asarray(las.classification))


def test_real_file_back_to_las_keeps_header_facts(laspy_data: Path, tmp_path: Path) -> None:
    src = laspy_data / "fullwave.laz"  # LAS 1.4 point format 10
    ply = tmp_path / "f.ply"
    assert exit_code(["-q", "export-map", str(src), "-o", str(ply)]) == 0
    out = tmp_path / "f.las"
    assert exit_code(["-q", "export-map", str(ply), "-o", str(out)]) == 0
    original, again = laspy.read(src), laspy.read(out)
    assert again.header.point_format.id == 7  # 6 + RGB carried from the source
    assert np.array_equal(np.asarray(again.gps_time), np.asarray(original.gps_time))
    assert np.array_equal(np.asarray(again.intensity), np.asarray(original.intensity))
    assert np.abs(np.asarray(again.x) - np.asarray(original.x)).max() <= 0.0005 + 1e-6
    assert np.array_equal(np.asarray(again.red), np.asarray(original.red))
    assert np.array_equal(read_cloud(out).time, read_cloud(src).time)
