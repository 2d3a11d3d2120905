"""OccupancyGrid and the map_server PGM + YAML files: round trips and the on-disk convention."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from lasermap_cli.errors import InputError
from lasermap_cli.io.grids import (
    OccupancyGrid,
    read_map_server,
    write_map_server,
    write_png_preview,
)


def _grid() -> OccupancyGrid:
    rng = np.random.default_rng(0)
    data = rng.choice(np.array([-1, 0, 100], dtype=np.int8), size=(37, 53), p=[0.3, 0.6, 0.1])
    return OccupancyGrid(data=data, resolution=0.05, origin=(-1.25, 3.5, 0.0))


@pytest.mark.parametrize("name", ["map", "map.yaml", "map.pgm"])
def test_round_trip(tmp_path: Path, name: str) -> None:
    grid = _grid()
    yaml_path = write_map_server(tmp_path / name, grid)
    assert yaml_path == tmp_path / "map.yaml" and (tmp_path / "map.pgm").is_file()
    back = read_map_server(yaml_path)
    assert back.resolution == grid.resolution and back.origin == grid.origin
    assert np.array_equal(back.data, grid.data)


def test_files_follow_map_server(tmp_path: Path) -> None:
    data = np.zeros((3, 4), np.int8)
    data[0, 0] = 100  # lowest y, lowest x: the bottom-left pixel of the image
    data[2, 3] = -1  # highest y, highest x: the top-right pixel
    write_map_server(tmp_path / "m", OccupancyGrid(data, 0.1, (1.0, 2.0, 0.0)))
    meta = yaml.safe_load((tmp_path / "m.yaml").read_text())
    assert meta == {
        "image": "m.pgm",
        "mode": "trinary",
        "resolution": 0.1,
        "origin": [1.0, 2.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    raw = (tmp_path / "m.pgm").read_bytes()
    assert raw.startswith(b"P5\n")
    pixels = np.frombuffer(raw[-12:], np.uint8).reshape(3, 4)
    assert pixels[2, 0] == 0 and pixels[0, 3] == 205 and pixels[1, 1] == 254


def test_reads_ascii_pgm_and_negate(tmp_path: Path) -> None:
    (tmp_path / "a.pgm").write_text("P2\n# comment\n2 1\n255\n0 255\n")
    (tmp_path / "a.yaml").write_text(
        "image: a.pgm\nresolution: 0.5\norigin: [0, 0, 0]\nnegate: 1\n"
    )
    grid = read_map_server(tmp_path / "a.yaml")
    assert grid.data.tolist() == [[0, 100]]


def test_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="map file not found"):
        read_map_server(tmp_path / "none.yaml")
    (tmp_path / "b.yaml").write_text("image: b.pgm\nresolution: 0.05\n")
    (tmp_path / "b.pgm").write_bytes(b"P5\n4 4\n255\n" + bytes(5))
    with pytest.raises(InputError, match="expected 4×4 pixels"):
        read_map_server(tmp_path / "b.yaml")
    (tmp_path / "c.yaml").write_text("resolution: 0.05\n")
    with pytest.raises(InputError, match="needs 'image' and 'resolution'"):
        read_map_server(tmp_path / "c.yaml")
    with pytest.raises(InputError, match="non-empty 2D array"):
        OccupancyGrid(np.zeros(3, np.int8), 0.05)


def test_cells_and_preview(tmp_path: Path) -> None:
    grid = _grid()
    centres = grid.cell_centres()
    rc = grid.world_to_cell(centres.reshape(-1, 2))
    rows, cols = np.indices(grid.shape)
    assert np.array_equal(rc[:, 0], rows.ravel()) and np.array_equal(rc[:, 1], cols.ravel())
    path = write_png_preview(tmp_path / "p.png", grid, np.array([[0.0, 4.0], [1.0, 4.5]]))
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
