"""E57 through libE57Format (pye57's bindings): one scan written, every scan read.

Columns: cartesianX/Y/Z double; intensity single; timeStamp double (log time in s);
columnIndex = slice mod 65536; rowIndex = beam mod 65536; colorRed/Green/Blue (uint8) when the
extras carry red/green/blue (scaled down to 255 where they exceed it; other extras are not
written). pye57's own ``write_scan_raw`` stores coordinates as single precision and has no
time field, so the scan is built here from the library's nodes. Reading concatenates every
scan with its pose applied and drops points flagged invalid.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.cloud import Cloud
from lasermap_cli.errors import InputError
from lasermap_cli.io.clouds.base import (
    RGB,
    ChunkWriter,
    Extras,
    GatheredChunks,
    Progress,
    StreamOptions,
    chunks,
    has_rgb,
    make_cloud,
)

if TYPE_CHECKING:
    import pye57
    from pye57 import libe57

__all__ = ["E57Format"]

logger = logging.getLogger(__name__)

_DESCRIPTION = (
    "lasermap export; timeStamp = log time (s); columnIndex = slice mod 65536; "
    "rowIndex = beam mod 65536"
)
_COLOUR_NODES = ("colorRed", "colorGreen", "colorBlue")
# what a scan is read into, per point field present in the file
_READ_TYPES = {
    "cartesianX": np.float64,
    "cartesianY": np.float64,
    "cartesianZ": np.float64,
    "intensity": np.float32,
    "timeStamp": np.float64,
    "columnIndex": np.longlong,
    "rowIndex": np.longlong,
    "cartesianInvalidState": np.longlong,
    "colorRed": np.longlong,
    "colorGreen": np.longlong,
    "colorBlue": np.longlong,
}
# (point field, stored dtype, full column) per column written; cast chunk by chunk
_Columns = list[tuple[str, "np.dtype[Any]", NDArray[Any]]]


class E57Format:
    """E57 with one scan; streamed files are gathered and written whole."""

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
        import pye57
        from pye57 import libe57

        path.unlink(missing_ok=True)  # libE57 creates the file itself
        e57 = pye57.E57(str(path), mode="w")
        try:
            imf = e57.image_file
            scan = _scan_node(imf)
            proto = libe57.StructureNode(imf)
            columns = _xyz_columns(imf, scan, proto, cloud)
            columns += _field_columns(imf, scan, proto, cloud, fields)
            columns += _colour_columns(imf, proto, extras)
            points = libe57.CompressedVectorNode(imf, proto, libe57.VectorNode(imf, True))
            scan.set("points", points)
            e57.data3d.append(scan)
            _write_points(imf, points, columns, len(cloud), chunk_points, progress)
        finally:
            e57.close()

    def chunk_writer(self, path: Path, options: StreamOptions) -> ChunkWriter:
        return GatheredChunks(self, path, options)

    def read(self, path: Path) -> tuple[Cloud, Extras]:
        import pye57

        e57 = pye57.E57(str(path), mode="r")
        clouds: list[Cloud] = []
        colours: list[NDArray[np.uint8]] = []
        try:
            for index in range(e57.scan_count):
                cloud, rgb = _read_scan(e57, index, path)
                clouds.append(cloud)
                if rgb is not None:
                    colours.append(rgb)
        finally:
            e57.close()
        cloud = Cloud.concatenate(clouds)
        extras: Extras = {}
        if colours and len(colours) == len(clouds):
            rgb = np.concatenate(colours)
            extras = {"red": rgb[:, 0], "green": rgb[:, 1], "blue": rgb[:, 2]}
        return cloud, extras


def _scan_node(imf: libe57.ImageFile) -> libe57.StructureNode:
    """The scan's guid, name and description; the column helpers add their limits."""
    import uuid

    from pye57 import libe57

    scan = libe57.StructureNode(imf)
    scan.set("guid", libe57.StringNode(imf, f"{{{uuid.uuid4()}}}"))
    scan.set("name", libe57.StringNode(imf, "lasermap cloud"))
    scan.set("description", libe57.StringNode(imf, _DESCRIPTION))
    return scan


def _float_column(
    imf: libe57.ImageFile,
    proto: libe57.StructureNode,
    name: str,
    values: NDArray[Any],
    precision: int,
) -> tuple[float, float]:
    """Declare the float column ``name`` bounded by ``values``; returns their (min, max)."""
    from pye57 import libe57

    lo, hi = float(values.min()), float(values.max())
    proto.set(name, libe57.FloatNode(imf, lo, precision, lo, hi))
    return lo, hi


def _xyz_columns(
    imf: libe57.ImageFile, scan: libe57.StructureNode, proto: libe57.StructureNode, cloud: Cloud
) -> _Columns:
    from pye57 import libe57

    bounds = libe57.StructureNode(imf)
    columns: _Columns = []
    for axis, letter in enumerate("xyz"):
        name = f"cartesian{letter.upper()}"
        lo, hi = _float_column(imf, proto, name, cloud.xyz[:, axis], libe57.E57_DOUBLE)
        bounds.set(f"{letter}Minimum", libe57.FloatNode(imf, lo))
        bounds.set(f"{letter}Maximum", libe57.FloatNode(imf, hi))
        columns.append((name, np.dtype(np.float64), cloud.xyz[:, axis]))
    scan.set("cartesianBounds", bounds)
    return columns


def _field_columns(
    imf: libe57.ImageFile,
    scan: libe57.StructureNode,
    proto: libe57.StructureNode,
    cloud: Cloud,
    fields: tuple[str, ...],
) -> _Columns:
    """intensity, timeStamp and the row/column indices that ``fields`` asks for."""
    from pye57 import libe57

    columns: _Columns = []
    if "intensity" in fields:
        lo, hi = _float_column(imf, proto, "intensity", cloud.intensity, libe57.E57_SINGLE)
        limits = libe57.StructureNode(imf)
        limits.set("intensityMinimum", libe57.FloatNode(imf, lo))
        limits.set("intensityMaximum", libe57.FloatNode(imf, hi))
        scan.set("intensityLimits", limits)
        columns.append(("intensity", np.dtype(np.float32), cloud.intensity))
    if "time" in fields:
        _float_column(imf, proto, "timeStamp", cloud.time, libe57.E57_DOUBLE)
        columns.append(("timeStamp", np.dtype(np.float64), cloud.time))
    index_bounds = libe57.StructureNode(imf)
    for key, field, values in (
        ("row", "beam", cloud.beam_index),
        ("column", "slice", cloud.slice_index),
    ):
        if field in fields:
            proto.set(f"{key}Index", libe57.IntegerNode(imf, 0, 0, 65535))
            # the uint16 cast wraps modulo 65536
            columns.append((f"{key}Index", np.dtype(np.uint16), values))
            index_bounds.set(f"{key}Minimum", libe57.IntegerNode(imf, 0))
            index_bounds.set(f"{key}Maximum", libe57.IntegerNode(imf, 65535))
    scan.set("indexBounds", index_bounds)
    return columns


def _colour_columns(imf: libe57.ImageFile, proto: libe57.StructureNode, extras: Extras) -> _Columns:
    """colorRed/Green/Blue from the red/green/blue extras, scaled to 255 where they exceed it."""
    from pye57 import libe57

    if not has_rgb(extras):
        return []
    scale = min(255.0 / max(float(max(extras[c].max() for c in RGB)), 1.0), 1.0)
    columns: _Columns = []
    for c, name in zip(RGB, _COLOUR_NODES, strict=True):
        proto.set(name, libe57.IntegerNode(imf, 0, 0, 255))
        scaled = np.clip(np.round(extras[c] * scale), 0, 255).astype(np.uint8)
        columns.append((name, np.dtype(np.uint8), scaled))
    return columns


def _write_points(
    imf: libe57.ImageFile,
    points: libe57.CompressedVectorNode,
    columns: _Columns,
    n: int,
    chunk_points: int,
    progress: Progress | None,
) -> None:
    """Stream the ``columns`` into ``points`` through buffers of at most ``chunk_points``."""
    from pye57 import libe57

    capacity = max(1, min(int(chunk_points), n))
    arrays = {name: np.empty(capacity, dt) for name, dt, _ in columns}
    buffers = libe57.VectorSourceDestBuffer()
    for name, _, _ in columns:
        buffers.append(libe57.SourceDestBuffer(imf, name, arrays[name], capacity, True, True))
    writer = points.writer(buffers)
    try:
        for part in chunks(n, capacity):
            m = part.stop - part.start
            for name, dt, values in columns:
                arrays[name][:m] = values[part].astype(dt, copy=False)
            writer.write(m)
            if progress is not None:
                progress(m)
    except BaseException:
        # libE57 closes a writer when it is freed, and crashes doing so once the file is closed:
        # free it now, while the file is still open (the temporary file is removed anyway)
        del writer
        raise
    writer.close()


def _read_scan(e57: pye57.E57, index: int, path: Path) -> tuple[Cloud, NDArray[np.uint8] | None]:
    """Scan ``index`` in the file's frame (its valid points) and its (n, 3) colours if any."""
    from pye57 import libe57

    header = e57.get_header(index)
    n = int(header.point_count)
    available = set(header.point_fields)
    if not {"cartesianX", "cartesianY", "cartesianZ"} <= available:
        raise InputError(f"{path}: scan {index} has no cartesian coordinates")
    arrays = {k: np.empty(n, dt) for k, dt in _READ_TYPES.items() if k in available}
    buffers = libe57.VectorSourceDestBuffer()
    for name, arr in arrays.items():
        buffers.append(libe57.SourceDestBuffer(e57.image_file, name, arr, n, True, True))
    if n:
        reader = header.points.reader(buffers)
        try:
            reader.read()
        except BaseException:
            del reader  # freed while the file is open, as the writer in `_write_points`
            raise
        reader.close()
    xyz = np.column_stack([arrays[f"cartesian{c}"] for c in "XYZ"])
    if header.has_pose():
        xyz = e57.to_global(xyz, header.rotation, header.translation)
    keep = (
        arrays["cartesianInvalidState"] == 0
        if "cartesianInvalidState" in arrays
        else np.ones(n, bool)
    )
    cloud = make_cloud(
        n,
        xyz,
        arrays.get("timeStamp"),
        arrays.get("intensity"),
        arrays.get("columnIndex"),
        arrays.get("rowIndex"),
    ).select(keep)
    if not all(c in arrays for c in _COLOUR_NODES):
        return cloud, None
    rgb = np.column_stack([arrays[c] for c in _COLOUR_NODES])
    return cloud, rgb[keep].astype(np.uint8)
