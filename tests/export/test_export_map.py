"""`lasermap export-map` on cloud files: options, filters, one-line errors, no truncation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from lasermap_cli.cloud import Cloud
from lasermap_cli.config.base import load_config
from lasermap_cli.config.export import ExportConfig
from lasermap_cli.io.clouds import read_cloud, write_cloud
from tests.cli_runner import run_captured

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture()
def cloud_file(tmp_path: Path) -> Path:
    rng = np.random.default_rng(0)
    n = 20_000
    xyz = rng.uniform(0, 10, (n, 3))
    c = Cloud(
        xyz,
        100.0 + np.arange(n) * 1e-3,
        rng.uniform(0, 1, n).astype(np.float32),
        np.arange(n) // 100,
        (np.arange(n) % 100).astype(np.int32),
    )
    return write_cloud(tmp_path / "in.laz", c, fields=("intensity", "time", "slice", "beam"))


def test_config_file_matches_model_defaults() -> None:
    from_file = load_config(ExportConfig, REPO / "configs" / "export.yaml")
    assert from_file == ExportConfig()
    keys = set(yaml.safe_load((REPO / "configs" / "export.yaml").read_text()))
    assert keys == set(ExportConfig.model_fields)


def test_default_output_and_filters(cloud_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_captured(
        [
            "-q",
            "export-map",
            str(cloud_file),
            "--format",
            "ply",
            "--voxel",
            "1.0",
            "--crop",
            "0,0,0,5,5,5",
            "--fields",
            "time,beam",
        ],
        capsys,
    )
    assert code == 0, out
    written = cloud_file.with_suffix(".ply")
    assert f"to {written}" in out
    back = read_cloud(written)
    assert np.all(back.xyz <= 5.0) and len(back) <= 125
    assert np.all(back.intensity == 0)  # intensity not among --fields
    assert np.all(back.beam_index == np.round((back.time - 100.0) * 1e3) % 100)


def test_same_format_gets_a_new_name(cloud_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _out, _ = run_captured(["-q", "export-map", str(cloud_file)], capsys)
    assert code == 0 and (cloud_file.parent / "in_export.laz").is_file()


def test_outliers_and_format_from_output(
    cloud_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _out, _ = run_captured(
        ["-q", "export-map", str(cloud_file), "-o", str(tmp_path / "o.e57"), "--remove-outliers"],
        capsys,
    )
    assert code == 0 and 15_000 < len(read_cloud(tmp_path / "o.e57")) <= 20_000


@pytest.mark.parametrize(
    ("args", "message", "code"),
    [
        (["--format", "xyz"], "unknown format 'xyz'", 3),
        (["-o", "OUT/c.txt"], r"unknown cloud format '\.txt'", 6),
        (["--format", "ply", "-o", "OUT/c.laz"], "does not match the format 'ply'", 6),
        (["--crop", "1,2,3"], "--crop needs six numbers", 3),
        (["--crop", "5,0,0,1,1,1"], "crop needs xmin < xmax", 3),
        (["--fields", "time,colour"], "fields", 3),
        (["--dynamic-removal"], "needs the survey trajectory", 4),
        (["--crop", "100,100,100,101,101,101"], "the filters removed every point", 6),
    ],
)
def test_one_line_errors(
    cloud_file: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    args: list[str],
    message: str,
    code: int,
) -> None:
    args = [a.replace("OUT", str(tmp_path)) for a in args]
    got, _out, err = run_captured(["export-map", str(cloud_file), *args], capsys)
    assert got == code, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lasermap: error: "), err
    import re

    assert re.search(message, lines[0]), lines[0]


def test_empty_and_nan_clouds(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    empty = tmp_path / "empty.ply"
    empty.write_bytes(
        b"ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty double x\n"
        b"property double y\nproperty double z\nend_header\n"
    )
    code, _, err = run_captured(["export-map", str(empty), "--format", "laz"], capsys)
    assert code == 6 and "holds no points: nothing to export" in err and len(err.splitlines()) == 1
    nan = tmp_path / "nan.ply"
    data = np.array([[0, 0, 0], [1, np.nan, 1], [2, 2, 2]], "<f8")
    nan.write_bytes(
        b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty double x\n"
        b"property double y\nproperty double z\nend_header\n" + data.tobytes()
    )
    code, _, err = run_captured(["export-map", str(nan), "--format", "laz"], capsys)
    assert code == 6 and "1 point(s) with NaN" in err and len(err.splitlines()) == 1


def test_missing_input_and_unwritable_output(
    cloud_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = run_captured(["export-map", str(tmp_path / "none.laz")], capsys)
    assert code == 4 and "no such survey folder or cloud file" in err
    blocker = tmp_path / "blocker"
    blocker.write_text("x")
    code, _, err = run_captured(
        ["export-map", str(cloud_file), "-o", str(blocker / "x" / "c.ply")], capsys
    )
    assert (
        code == 6 and err.startswith("lasermap: error: cannot write") and len(err.splitlines()) == 1
    )
    folder = tmp_path / "empty_survey"
    folder.mkdir()
    code, _, err = run_captured(["export-map", str(folder)], capsys)
    assert code == 4 and "holds no cloud (cloud.laz or cloud_unwound.laz)" in err


def test_failed_export_never_truncates_existing_output(
    cloud_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "keep.ply"
    target.write_bytes(b"the previous export")
    bad = tmp_path / "bad.laz"
    bad.write_bytes(b"LASF broken")
    code, _, err = run_captured(["export-map", str(bad), "-o", str(target)], capsys)
    assert code == 4 and "not a readable LAZ cloud" in err
    code, _, err = run_captured(
        ["export-map", str(cloud_file), "-o", str(target), "--crop", "50,50,50,60,60,60"], capsys
    )
    assert code == 6
    assert target.read_bytes() == b"the previous export"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["in.laz", "keep.ply", "bad.laz"])


def test_help_explains(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_captured(["export-map", "--help"], capsys)
    assert code == 0 and "lasermap export-map survey_out" in out and "--dynamic-removal" in out
    code, out, _ = run_captured(["compare-maps", "--help"], capsys)
    assert code == 0 and "Δ" in out
