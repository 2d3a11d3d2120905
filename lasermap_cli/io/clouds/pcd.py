"""PCD v0.7: written as ``DATA binary``; read ascii, binary, and binary_compressed (open3d).

xyz is ``F 4`` (what PCL and open3d's legacy reader expect) when every coordinate is below
`PCD_FLOAT32_LIMIT` (1024 m, rounding < 0.031 mm), else ``F 8`` (read by open3d's tensor API
``o3d.t.io.read_point_cloud`` and PCL, not by open3d's legacy reader). ``intensity`` is ``F 4``,
``time`` ``F 8`` (log time in s), ``slice`` and ``beam`` ``I 4``; extras are fields of their own
type. Fields that are not cloud attributes come back as extras (``_`` padding is dropped).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.cloud import Cloud
from lasermap_cli.errors import InputError
from lasermap_cli.io.clouds.base import (
    ChunkWriter,
    Extras,
    GatheredChunks,
    Progress,
    StreamOptions,
)
from lasermap_cli.io.clouds.columns import from_columns, record_layout, write_records

__all__ = ["PCD_FLOAT32_LIMIT", "PcdFormat"]

logger = logging.getLogger(__name__)

PCD_FLOAT32_LIMIT = 1024.0  # metres; below it float32 rounds xyz by < 0.031 mm
_TYPE_LETTERS = {"f": "F", "i": "I", "u": "U"}  # numpy kind → PCD TYPE


class PcdFormat:
    """Binary PCD; streamed files are gathered and written whole (the header states the count)."""

    def write(
        self,
        path: Path,
        cloud: Cloud,
        *,
        fields: tuple[str, ...],
        extras: Extras,
        chunk_points: int,
        progress: Progress | None,
    ) -> None:
        # float32 xyz where it is exact to 0.05 mm (|coordinate| < PCD_FLOAT32_LIMIT m): the format
        # PCL and open3d's legacy reader expect; georeferenced (large) coordinates stay float64.
        small = float(np.abs(cloud.xyz).max()) < PCD_FLOAT32_LIMIT
        layout = record_layout(cloud, fields, extras, xyz_dtype="<f4" if small else "<f8")
        n = len(cloud)
        header = "\n".join(
            [
                "# .PCD v0.7 - Point Cloud Data file format (lasermap; time = log time in s)",
                "VERSION 0.7",
                "FIELDS " + " ".join(name for name, _, _ in layout),
                "SIZE " + " ".join(str(dt.itemsize) for _, dt, _ in layout),
                "TYPE " + " ".join(_TYPE_LETTERS[dt.kind] for _, dt, _ in layout),
                "COUNT " + " ".join("1" for _ in layout),
                f"WIDTH {n}",
                "HEIGHT 1",
                "VIEWPOINT 0 0 0 1 0 0 0",
                f"POINTS {n}",
                "DATA binary",
            ]
        )
        with path.open("wb") as handle:
            handle.write((header + "\n").encode("ascii"))
            write_records(handle, layout, n, chunk_points, progress)

    def chunk_writer(self, path: Path, options: StreamOptions) -> ChunkWriter:
        return GatheredChunks(self, path, options)

    def read(self, path: Path) -> tuple[Cloud, Extras]:
        with path.open("rb") as handle:
            head = _read_header(handle, path)
            try:
                names = head["FIELDS"]
                sizes = [int(s) for s in head["SIZE"]]
                kinds = head["TYPE"]
                counts = [int(c) for c in head.get("COUNT", ["1"] * len(names))]
                n = int(head.get("POINTS", [0])[0]) or int(head["WIDTH"][0]) * int(
                    head.get("HEIGHT", ["1"])[0]
                )
            except (KeyError, ValueError, IndexError) as err:
                raise InputError(f"{path}: malformed PCD header ({err})") from err
            mode = head["DATA"][0].lower()
            letters = {v: k for k, v in _TYPE_LETTERS.items()}
            cols = [
                (name, f"<{letters[k.upper()]}{s}", c)
                for name, s, k, c in zip(names, sizes, kinds, counts, strict=False)
            ]
            if mode == "binary":
                dtype = np.dtype([(name, t, (c,)) if c > 1 else (name, t) for name, t, c in cols])
                raw = np.fromfile(handle, dtype=dtype, count=n)
                if len(raw) != n:
                    raise InputError(f"{path}: truncated PCD ({len(raw)} of {n} points)")
                data = {name: np.ascontiguousarray(raw[name]) for name, _, c in cols if c == 1}
            elif mode == "ascii":
                table = np.loadtxt(handle, max_rows=n, ndmin=2) if n else np.zeros((0, sum(counts)))
                data = {}
                col = 0
                for name, t, c in cols:
                    if c == 1:
                        data[name] = table[:, col].astype(t)
                    col += c
            else:
                return _read_open3d(path)
        data.pop("_", None)
        return from_columns(path, n, data)


def _read_header(handle: BinaryIO, path: Path) -> dict[str, list[str]]:
    """The header's lines by their upper-case keyword, up to DATA; ``handle`` is left at the data."""
    head: dict[str, list[str]] = {}
    while True:
        line = handle.readline()
        if not line:
            raise InputError(f"{path}: PCD header has no DATA line")
        words = line.decode("ascii", "replace").split()
        if not words or words[0].startswith("#"):
            continue
        head[words[0].upper()] = words[1:]
        if words[0].upper() == "DATA":
            return head


def _read_open3d(path: Path) -> tuple[Cloud, Extras]:
    """binary_compressed (and anything else open3d reads) through open3d's tensor API."""
    import open3d as o3d

    pcd = o3d.t.io.read_point_cloud(path)
    data: dict[str, NDArray[Any]] = {}
    for key in pcd.point:
        values = pcd.point[key].numpy()
        if key == "positions":
            data["x"], data["y"], data["z"] = values[:, 0], values[:, 1], values[:, 2]
        elif values.ndim == 2 and values.shape[1] == 1:
            data[key] = values[:, 0]
    n = len(data.get("x", ()))
    return from_columns(path, n, data)
