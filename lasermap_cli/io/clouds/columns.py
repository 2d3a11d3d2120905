"""Flat binary records shared by PLY and PCD: one typed column per attribute, little endian.

Both formats store the same columns (xyz, the chosen fields, the extras) and read back through
the same name mapping, so the layout, the packing and the column → `Cloud` step live here.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.cloud import Cloud
from lasermap_cli.errors import InputError
from lasermap_cli.io.clouds.base import Extras, Progress, chunks, make_cloud

__all__ = ["Layout", "from_columns", "pack", "record_layout", "write_records"]

logger = logging.getLogger(__name__)

Layout = list[tuple[str, "np.dtype[Any]", NDArray[Any]]]
"""(name, stored dtype, full column) for every column of a file, in file order."""

# the names a file may give each Cloud attribute, the first found wins
_TIME_NAMES = ("time", "timestamp", "t", "gps_time")
_INTENSITY_NAMES = ("intensity", "scalar_intensity")
_SLICE_NAMES = ("slice", "point_source_id")
_USED = {"x", "y", "z", *_TIME_NAMES, *_INTENSITY_NAMES, *_SLICE_NAMES, "beam"}


def _storage_dtype(values: NDArray[Any]) -> np.dtype[Any]:
    """A dtype PLY/PCD can hold for ``values`` (64-bit ints become int32 when they fit)."""
    dt = values.dtype
    if dt.kind == "f":
        return np.dtype("<f8") if dt.itemsize > 4 else np.dtype("<f4")
    if dt.itemsize <= 4:
        return dt.newbyteorder("<")
    if len(values) == 0 or (values.min() >= -(2**31) and values.max() < 2**31):
        return np.dtype("<i4")
    return np.dtype("<f8")


def record_layout(
    cloud: Cloud, fields: tuple[str, ...], extras: Extras, *, xyz_dtype: str = "<f8"
) -> Layout:
    """The columns of ``cloud`` with ``fields`` and ``extras``, xyz stored as ``xyz_dtype``."""
    xyz_dt = np.dtype(xyz_dtype)
    layout: Layout = [
        ("x", xyz_dt, cloud.xyz[:, 0]),
        ("y", xyz_dt, cloud.xyz[:, 1]),
        ("z", xyz_dt, cloud.xyz[:, 2]),
    ]
    if "intensity" in fields:
        layout.append(("intensity", np.dtype("<f4"), cloud.intensity))
    if "time" in fields:
        layout.append(("time", np.dtype("<f8"), cloud.time))
    if "slice" in fields:
        layout.append(("slice", _storage_dtype(cloud.slice_index), cloud.slice_index))
    if "beam" in fields:
        layout.append(("beam", np.dtype("<i4"), cloud.beam_index))
    for name, values in extras.items():
        layout.append((name, _storage_dtype(values), values))
    return layout


def pack(layout: Layout, part: slice) -> bytes:
    """The records of the points ``part.start`` to ``part.stop``, packed as the file stores them."""
    block = np.empty(part.stop - part.start, [(name, dt) for name, dt, _ in layout])
    for name, _, column in layout:
        block[name] = column[part]
    return block.tobytes()


def write_records(
    handle: BinaryIO, layout: Layout, n: int, chunk_points: int, progress: Progress | None
) -> None:
    """Write the ``n`` records of ``layout`` to ``handle``, ``chunk_points`` at a time."""
    for part in chunks(n, chunk_points):
        handle.write(pack(layout, part))
        if progress is not None:
            progress(part.stop - part.start)


def from_columns(path: Path, n: int, data: dict[str, NDArray[Any]]) -> tuple[Cloud, Extras]:
    """A cloud from named columns (PLY properties, PCD fields); unknown names become extras."""
    if not all(k in data for k in "xyz"):
        raise InputError(f"{path}: the file has no x, y, z fields")
    xyz = np.column_stack([data["x"], data["y"], data["z"]]) if n else np.zeros((0, 3))
    time = next((data[k] for k in _TIME_NAMES if k in data), None)
    intensity = next((data[k] for k in _INTENSITY_NAMES if k in data), None)
    slice_index = next((data[k] for k in _SLICE_NAMES if k in data), None)
    beam = data.get("beam")
    extras = {k: v for k, v in data.items() if k not in _USED}
    return make_cloud(n, xyz, time, intensity, slice_index, beam), extras
