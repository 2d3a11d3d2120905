"""Point cloud files: LAS 1.4 / LAZ, binary PLY, binary PCD and E57, written atomically in chunks.

The format follows the extension (``.las``, ``.laz``, ``.ply``, ``.pcd``, ``.e57``).

Field mapping (``fields`` names the optional per-point attributes to write besides xyz):

- xyz — LAS/LAZ: X/Y/Z int32 with scale 0.0001 m and offset floor(min) per axis (stated in the
  header); PLY: ``x y z`` double; PCD: ``F 4`` or ``F 8`` (below); E57: cartesianX/Y/Z double.
- intensity — LAS: uint16 = round(intensity · scale) (scale below); PLY ``intensity`` float;
  PCD ``F 4``; E57 intensity float.
- time — LAS: gps_time = log time in s; PLY ``time`` double; PCD ``F 8``; E57 timeStamp double.
- slice — LAS: point_source_id = slice mod 65536, plus extra bytes ``slice`` (int64) when it
  wraps; PLY/PCD ``slice`` int32; E57 columnIndex = slice mod 65536.
- beam — LAS extra bytes ``beam`` (int32); PLY/PCD ``beam`` int32; E57 rowIndex = beam mod 65536.

LAS files are version 1.4, point format 6 (7 when the extras carry red/green/blue).
PCD stores xyz as float32 (what PCL and open3d's legacy reader expect) when every coordinate is
below `PCD_FLOAT32_LIMIT` (1024 m, rounding < 0.031 mm), else float64 (read by open3d's tensor
API ``o3d.t.io.read_point_cloud`` and PCL, not by open3d's legacy reader).

Intensity scaling for LAS: values that are all integers in [0, 65535] (e.g. read from a LAS file)
are stored as they are (scale 1); otherwise ``scale = 65535 / max(intensity)``, so the stored value
recovers the float to max/65535 (negative values clip to 0). The scale is stated in a VLR (user id ``lasermap``, record 1, a
JSON document) and undone by `read_cloud`; files without it give the raw uint16 as float.

Reading accepts any LAS/LAZ (any point format), binary or ASCII PLY, PCD (ascii, binary,
binary_compressed through open3d) and E57 (all scans concatenated, poses applied). Attributes a
file lacks are zero. `read_cloud_fields` also returns the other per-point fields a file carries
(LAS classification/returns/RGB/extra bytes, PLY/PCD unknown properties) so conversions keep them.
"""

from __future__ import annotations

import json
import logging
import os
import re
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.cloud import Cloud
from lasermap_cli.errors import ExportError, InputError
from lasermap_cli.io.atomic import atomic_path

__all__ = [
    "CLOUD_FIELDS",
    "CLOUD_FORMATS",
    "DEFAULT_FIELDS",
    "LAS_SCALE",
    "PCD_FLOAT32_LIMIT",
    "CloudWriter",
    "check_cloud",
    "cloud_format",
    "las_intensity_scale",
    "read_cloud",
    "read_cloud_fields",
    "write_cloud",
]

logger = logging.getLogger(__name__)

CLOUD_FORMATS: tuple[str, ...] = ("laz", "las", "ply", "pcd", "e57")
CLOUD_FIELDS: tuple[str, ...] = ("intensity", "time", "slice", "beam")
DEFAULT_FIELDS: tuple[str, ...] = ("intensity", "time", "slice")
LAS_SCALE = 0.0001  # metres per LAS integer unit (sub-millimetre)
PCD_FLOAT32_LIMIT = 1024.0  # metres; below it float32 rounds xyz by < 0.031 mm
LAS_POINT_FORMAT = 6  # LAS 1.4: gps_time, intensity, point_source_id, 16-bit returns
LAS_POINT_FORMAT_RGB = 7  # the same plus red/green/blue, used when the extras carry colours
_VLR_USER = "lasermap"
_VLR_RECORD = 1
# LAS fields carried as extras when read (besides those mapped onto Cloud).
_LAS_EXTRA_DIMS = (
    "classification",
    "return_number",
    "number_of_returns",
    "user_data",
    "red",
    "green",
    "blue",
)

Extras = dict[str, NDArray[Any]]
Layout = list[tuple[str, "np.dtype[Any]", NDArray[Any]]]
Progress = Callable[[int], None]


# --------------------------------------------------------------------------------------------
# common


def cloud_format(path: str | os.PathLike[str]) -> str:
    """The format name (``laz``, ``las``, ``ply``, ``pcd``, ``e57``) from ``path``'s extension."""
    suffix = Path(path).suffix.lower().lstrip(".")
    if suffix not in CLOUD_FORMATS:
        known = ", ".join(f".{f}" for f in CLOUD_FORMATS)
        raise ExportError(
            f"unknown cloud format '{Path(path).suffix or Path(path).name}' (known: {known})"
        )
    return suffix


def check_cloud(cloud: Cloud) -> None:
    """Raise `ExportError` for an empty cloud or one with non-finite coordinates or times."""
    if len(cloud) == 0:
        raise ExportError("the cloud is empty: nothing to export")
    bad = ~np.isfinite(cloud.xyz).all(axis=1)
    if bad.any():
        raise ExportError(
            f"the cloud has {int(bad.sum())} point(s) with NaN or infinite coordinates "
            f"(first at index {int(np.flatnonzero(bad)[0])})"
        )
    if not np.isfinite(cloud.time).all():
        raise ExportError("the cloud has NaN or infinite point times")


def _check_fields(fields: Sequence[str]) -> tuple[str, ...]:
    out = tuple(dict.fromkeys(f.strip().lower() for f in fields if f.strip()))
    if unknown := [f for f in out if f not in CLOUD_FIELDS]:
        raise ExportError(
            f"unknown cloud field(s) {', '.join(unknown)} (known: {', '.join(CLOUD_FIELDS)})"
        )
    return out


def _check_extras(extras: Mapping[str, NDArray[Any]] | None, n: int) -> Extras:
    out: Extras = {}
    for name, values in (extras or {}).items():
        arr = np.asarray(values)
        if arr.shape != (n,):
            raise ExportError(f"extra field '{name}' has shape {arr.shape}, expected ({n},)")
        if name in ("x", "y", "z", *CLOUD_FIELDS):
            continue
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
            raise ExportError(f"extra field name '{name}' is not a plain identifier")
        if arr.dtype.kind not in "biuf":
            raise ExportError(f"extra field '{name}' is not numeric ({arr.dtype})")
        out[name] = arr if arr.dtype != np.bool_ else arr.astype(np.uint8)
    return out


def _one_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return f"{err.__class__.__name__}: {text[0] if text else ''}".rstrip(": ")


def _chunks(n: int, size: int) -> Iterator[slice]:
    size = max(int(size), 1)
    for start in range(0, n, size):
        yield slice(start, min(start + size, n))


def las_intensity_scale(intensity: NDArray[np.float32]) -> float:
    """Scale mapping float intensity onto LAS uint16 (see the module docstring)."""
    if len(intensity) == 0:
        return 1.0
    lo = float(np.min(intensity))
    hi = float(np.max(intensity))
    if lo >= 0.0 and hi <= 65535.0 and np.all(intensity == np.round(intensity)):
        return 1.0
    if hi <= 0.0:
        return 1.0
    return 65535.0 / hi


def write_cloud(
    path: str | os.PathLike[str],
    cloud: Cloud,
    *,
    fields: Sequence[str] = DEFAULT_FIELDS,
    chunk_points: int = 2_000_000,
    extras: Mapping[str, NDArray[Any]] | None = None,
    progress: Progress | None = None,
) -> Path:
    """Write ``cloud`` to ``path`` in the format of its extension, atomically, in chunks.

    ``fields`` picks the attributes besides xyz (``intensity``, ``time``, ``slice``, ``beam``);
    ``extras`` adds further per-point numeric fields (LAS: standard dimension of that name or
    extra bytes; PLY/PCD: properties; E57: only ``red/green/blue``). ``progress`` is called with
    the points written per chunk. Raises `ExportError` for an empty cloud, NaN coordinates, an
    unknown format or an unwritable path; an existing file is only replaced on success.
    """
    path = Path(path)
    fmt = cloud_format(path)
    chosen = _check_fields(fields)
    check_cloud(cloud)
    extra = _check_extras(extras, len(cloud))
    writer = {
        "las": _write_las,
        "laz": _write_las,
        "ply": _write_ply,
        "pcd": _write_pcd,
        "e57": _write_e57,
    }[fmt]
    try:
        with atomic_path(path) as tmp:
            writer(tmp, cloud, chosen, extra, chunk_points, progress, fmt == "laz")
    except ExportError:
        raise
    except OSError as err:
        raise ExportError(f"cannot write {path}: {err.strerror or err}") from err
    except Exception as err:  # library errors (laspy, lazrs, libE57) become one line
        raise ExportError(f"cannot write {path}: {_one_line(err)}") from err
    logger.debug("wrote %d points to %s", len(cloud), path)
    return path


def read_cloud(path: str | os.PathLike[str]) -> Cloud:
    """Read a LAS/LAZ, PLY, PCD or E57 file into a `Cloud` (missing attributes are zero)."""
    return read_cloud_fields(path)[0]


def read_cloud_fields(path: str | os.PathLike[str]) -> tuple[Cloud, Extras]:
    """Read a cloud file; also return its other per-point fields by name (possibly empty)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"cloud file not found: {path}")
    suffix = path.suffix.lower().lstrip(".")
    if suffix not in CLOUD_FORMATS:
        known = ", ".join(f".{f}" for f in CLOUD_FORMATS)
        raise InputError(f"{path}: unknown cloud format '{path.suffix}' (known: {known})")
    reader = {
        "las": _read_las,
        "laz": _read_las,
        "ply": _read_ply,
        "pcd": _read_pcd,
        "e57": _read_e57,
    }[suffix]
    try:
        return reader(path)
    except InputError:
        raise
    except Exception as err:
        raise InputError(
            f"{path}: not a readable {suffix.upper()} cloud ({_one_line(err)})"
        ) from err


def _make_cloud(
    n: int,
    xyz: NDArray[Any],
    time: NDArray[Any] | None = None,
    intensity: NDArray[Any] | None = None,
    slice_index: NDArray[Any] | None = None,
    beam: NDArray[Any] | None = None,
) -> Cloud:
    return Cloud(
        np.ascontiguousarray(xyz, np.float64).reshape(n, 3),
        np.zeros(n) if time is None else np.asarray(time, np.float64),
        np.zeros(n, np.float32) if intensity is None else np.asarray(intensity, np.float32),
        np.zeros(n, np.int64) if slice_index is None else np.asarray(slice_index, np.int64),
        np.zeros(n, np.int32) if beam is None else np.asarray(beam, np.int32),
    )


# --------------------------------------------------------------------------------------------
# LAS / LAZ


def _las_scale_offset(xyz: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    lo = xyz.min(axis=0)
    hi = xyz.max(axis=0)
    offsets = np.floor(lo)
    scales = np.full(3, LAS_SCALE)
    # widen the scale by decades where the extent would overflow int32 (> 214 km at 0.1 mm)
    for axis in range(3):
        while (hi[axis] - offsets[axis]) / scales[axis] > 2_000_000_000:
            scales[axis] *= 10.0
    return scales, offsets


def _las_header(
    scales: NDArray[np.float64],
    offsets: NDArray[np.float64],
    fields: tuple[str, ...],
    *,
    intensity_scale: float,
    slice_extra: bool,
    extras: Extras,
) -> tuple[Any, list[str]]:
    """LAS 1.4 header (point format 6, 7 with RGB) with the field scaling in a lasermap VLR;
    also the names of the ``extras`` columns it carries."""
    import laspy

    rgb = all(c in extras for c in ("red", "green", "blue"))
    header = laspy.LasHeader(
        point_format=LAS_POINT_FORMAT_RGB if rgb else LAS_POINT_FORMAT, version="1.4"
    )
    header.scales = scales
    header.offsets = offsets
    header.generating_software = "lasermap"
    header.system_identifier = "lasermap export"
    standard = set(header.point_format.dimension_names)
    if slice_extra:
        header.add_extra_dim(laspy.ExtraBytesParams("slice", "int64", "scanner slice index"))
    if "beam" in fields:
        header.add_extra_dim(laspy.ExtraBytesParams("beam", "int32", "point index in its slice"))
    extra_names = []
    for name, values in extras.items():
        if name in standard:
            extra_names.append(name)
            continue
        if name in ("X", "Y", "Z"):
            continue
        header.add_extra_dim(laspy.ExtraBytesParams(name, values.dtype.str.lstrip("<>|=")))
        extra_names.append(name)
    meta = {
        "intensity_scale": intensity_scale,
        "intensity": "las = round(intensity * intensity_scale), clipped to [0, 65535]",
        "gps_time": "log time in seconds",
        "point_source_id": "scanner slice index mod 65536",
        "xyz_scale_m": [float(v) for v in scales],
        "xyz_offset_m": [float(v) for v in offsets],
        "fields": list(fields),
        "extras": extra_names,
    }
    header.vlrs.append(
        laspy.VLR(
            user_id=_VLR_USER,
            record_id=_VLR_RECORD,
            description="lasermap field scaling",
            record_data=json.dumps(meta).encode(),
        )
    )
    return header, extra_names


def _las_record(
    header: Any,
    cloud: Cloud,
    fields: tuple[str, ...],
    *,
    intensity_scale: float,
    slice_extra: bool,
    extras: Extras,
) -> Any:
    """The LAS point record of ``cloud`` (and its ``extras`` columns) under ``header``."""
    import laspy

    m = len(cloud)
    record = laspy.ScaleAwarePointRecord.zeros(m, header=header)
    for axis, name in enumerate("XYZ"):
        value = np.round((cloud.xyz[:, axis] - header.offsets[axis]) / header.scales[axis])
        if m and np.abs(value).max() >= 2**31:
            raise ExportError("points lie over 214 km from the LAS offset")
        record[name] = value.astype(np.int32)
    record.return_number = np.ones(m, np.uint8)
    record.number_of_returns = np.ones(m, np.uint8)
    if "intensity" in fields:
        value = np.round(cloud.intensity.astype(np.float64) * intensity_scale)
        record.intensity = np.clip(value, 0, 65535).astype(np.uint16)
    if "time" in fields:
        record.gps_time = cloud.time
    if "slice" in fields:
        record.point_source_id = (cloud.slice_index % 65536).astype(np.uint16)
        if slice_extra:
            record["slice"] = cloud.slice_index
    if "beam" in fields:
        record["beam"] = cloud.beam_index
    for name, values in extras.items():
        record[name] = values
    return record


def _open_las(path: Path, header: Any, compress: bool) -> Any:
    import laspy

    kwargs: dict[str, Any] = {"laz_backend": _laz_backend()} if compress else {}
    return laspy.open(path, mode="w", header=header, do_compress=compress, **kwargs)


def _write_las(
    tmp: Path,
    cloud: Cloud,
    fields: tuple[str, ...],
    extras: Extras,
    chunk_points: int,
    progress: Progress | None,
    compress: bool,
) -> None:
    scales, offsets = _las_scale_offset(cloud.xyz)
    i_scale = las_intensity_scale(cloud.intensity) if "intensity" in fields else 1.0
    wraps = "slice" in fields and (
        int(cloud.slice_index.min()) < 0 or int(cloud.slice_index.max()) > 65535
    )
    header, extra_names = _las_header(
        scales, offsets, fields, intensity_scale=i_scale, slice_extra=wraps, extras=extras
    )
    with _open_las(tmp, header, compress) as writer:
        for part in _chunks(len(cloud), chunk_points):
            record = _las_record(
                header,
                cloud.select(np.arange(part.start, part.stop)),
                fields,
                intensity_scale=i_scale,
                slice_extra=wraps,
                extras={name: extras[name][part] for name in extra_names},
            )
            writer.write_points(record)
            if progress is not None:
                progress(part.stop - part.start)


def _read_las(path: Path, chunk_points: int = 2_000_000) -> tuple[Cloud, Extras]:
    """Stream a LAS/LAZ file in chunks into preallocated arrays (no second full copy)."""
    import laspy

    with laspy.open(path) as reader:
        header = reader.header
        n = int(header.point_count)
        names = set(header.point_format.dimension_names)
        extra_dims = set(header.point_format.extra_dimension_names)
        meta: dict[str, Any] = {}
        for vlr in header.vlrs:
            if vlr.user_id == _VLR_USER and vlr.record_id == _VLR_RECORD:
                try:
                    meta = json.loads(bytes(vlr.record_data).decode())
                except (ValueError, UnicodeDecodeError, AttributeError):
                    meta = {}
        i_scale = float(meta.get("intensity_scale", 1.0)) or 1.0
        wanted = [d for d in _LAS_EXTRA_DIMS if d in names]
        if meta:  # our own file: only the standard dimensions it was given as extras
            written = set(meta.get("extras", ()))
            wanted = [d for d in wanted if d in written]
        wanted += sorted(extra_dims - {"slice", "beam"})
        xyz = np.empty((n, 3))
        time = np.zeros(n)
        intensity = np.empty(n, np.float32)
        slice_index = np.empty(n, np.int64)
        beam = np.zeros(n, np.int32)
        extras: Extras = {}
        start = 0
        for points in reader.chunk_iterator(chunk_points):
            m = len(points)
            part = slice(start, start + m)
            xyz[part, 0] = points.x
            xyz[part, 1] = points.y
            xyz[part, 2] = points.z
            intensity[part] = np.asarray(points.intensity, np.float64) / i_scale
            if "gps_time" in names:
                time[part] = points.gps_time
            slice_index[part] = points["slice"] if "slice" in extra_dims else points.point_source_id
            if "beam" in extra_dims:
                beam[part] = points["beam"]
            for name in wanted:
                values = np.asarray(points[name])
                if values.ndim != 1:
                    continue
                if name not in extras:
                    extras[name] = np.empty(n, values.dtype)
                extras[name][part] = values
            start += m
    if start != n:
        raise InputError(f"{path}: truncated ({start} of {n} points)")
    return Cloud(xyz, time, intensity, slice_index, beam), extras


# --------------------------------------------------------------------------------------------
# PLY

_PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
_PLY_NAMES = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort", "i4": "int"}
_PLY_NAMES.update({"u4": "uint", "f4": "float", "f8": "double"})


def _storage_dtype(values: NDArray[Any], *, allow_64bit_int: bool = False) -> np.dtype[Any]:
    """A dtype PLY/PCD can hold for ``values`` (64-bit ints become int32 when they fit)."""
    dt = values.dtype
    if dt.kind == "f":
        return np.dtype("<f8") if dt.itemsize > 4 else np.dtype("<f4")
    if dt.itemsize <= 4 or allow_64bit_int:
        return dt.newbyteorder("<")
    if len(values) == 0 or (values.min() >= -(2**31) and values.max() < 2**31):
        return np.dtype("<i4")
    return np.dtype("<f8")


def _record_layout(
    cloud: Cloud, fields: tuple[str, ...], extras: Extras, *, xyz_dtype: str = "<f8"
) -> Layout:
    """(name, stored dtype, full column) for every column of a PLY/PCD file."""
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
        dt = _storage_dtype(cloud.slice_index)
        layout.append(("slice", dt, cloud.slice_index))
    if "beam" in fields:
        layout.append(("beam", np.dtype("<i4"), cloud.beam_index))
    for name, values in extras.items():
        layout.append((name, _storage_dtype(values), values))
    return layout


def _write_records(
    handle: BinaryIO,
    layout: Layout,
    n: int,
    chunk_points: int,
    progress: Progress | None,
) -> None:
    dtype = np.dtype([(name, dt) for name, dt, _ in layout])
    for part in _chunks(n, chunk_points):
        block = np.empty(part.stop - part.start, dtype)
        for name, _, column in layout:
            block[name] = column[part]
        handle.write(block.tobytes())
        if progress is not None:
            progress(part.stop - part.start)


def _write_ply(
    tmp: Path,
    cloud: Cloud,
    fields: tuple[str, ...],
    extras: Extras,
    chunk_points: int,
    progress: Progress | None,
    compress: bool,
) -> None:
    layout = _record_layout(cloud, fields, extras)
    lines = ["ply", "format binary_little_endian 1.0", "comment generated by lasermap"]
    lines.append("comment time: log time in seconds; slice: scanner slice index")
    lines.append(f"element vertex {len(cloud)}")
    lines += [f"property {_PLY_NAMES[dt.str.lstrip('<>|=')]} {name}" for name, dt, _ in layout]
    lines.append("end_header")
    with tmp.open("wb") as handle:
        handle.write(("\n".join(lines) + "\n").encode("ascii"))
        _write_records(handle, layout, len(cloud), chunk_points, progress)


def _parse_ply_header(
    handle: BinaryIO, path: Path
) -> tuple[str, list[tuple[str, int, list[tuple[str, str | None, str]]]]]:
    if handle.readline().strip() != b"ply":
        raise InputError(f"{path}: not a PLY file (no 'ply' magic)")
    fmt = ""
    elements: list[tuple[str, int, list[tuple[str, str | None, str]]]] = []
    while True:
        line = handle.readline()
        if not line:
            raise InputError(f"{path}: PLY header has no end_header")
        words = line.decode("ascii", "replace").split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "end_header":
            break
        if words[0] == "format":
            fmt = words[1]
        elif words[0] == "element":
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property" and elements:
            if words[1] == "list":
                elements[-1][2].append((words[4], words[2], words[3]))
            else:
                elements[-1][2].append((words[2], None, words[1]))
    return fmt, elements


def _read_ply(path: Path) -> tuple[Cloud, Extras]:
    with path.open("rb") as handle:
        fmt, elements = _parse_ply_header(handle, path)
        if not elements or elements[0][0] != "vertex":
            raise InputError(f"{path}: PLY file has no leading vertex element")
        _, n, props = elements[0]
        if any(p[1] is not None for p in props):
            raise InputError(f"{path}: list properties in the vertex element are not supported")
        try:
            types = [_PLY_TYPES[p[2]] for p in props]
        except KeyError as err:
            raise InputError(f"{path}: unknown PLY property type {err}") from err
        if fmt == "ascii":
            table = np.loadtxt(handle, max_rows=n, ndmin=2) if n else np.zeros((0, len(props)))
            data = {
                p[0]: table[:, i].astype(t)
                for i, (p, t) in enumerate(zip(props, types, strict=True))
            }
        elif fmt in ("binary_little_endian", "binary_big_endian"):
            order = "<" if fmt == "binary_little_endian" else ">"
            dtype = np.dtype([(p[0], order + t) for p, t in zip(props, types, strict=True)])
            raw = np.fromfile(handle, dtype=dtype, count=n)
            if len(raw) != n:
                raise InputError(f"{path}: truncated PLY ({len(raw)} of {n} vertices)")
            data = {
                name: raw[name].astype(raw.dtype[name].newbyteorder("="))
                for name in dtype.names or ()
            }
        else:
            raise InputError(f"{path}: unknown PLY format '{fmt}'")
    return _from_columns(path, n, data)


def _from_columns(path: Path, n: int, data: dict[str, NDArray[Any]]) -> tuple[Cloud, Extras]:
    if not all(k in data for k in "xyz"):
        raise InputError(f"{path}: the file has no x, y, z fields")
    xyz = np.column_stack([data["x"], data["y"], data["z"]]) if n else np.zeros((0, 3))
    time = next((data[k] for k in ("time", "timestamp", "t", "gps_time") if k in data), None)
    intensity = next((data[k] for k in ("intensity", "scalar_intensity") if k in data), None)
    slice_index = next((data[k] for k in ("slice", "point_source_id") if k in data), None)
    beam = data.get("beam")
    used = {"x", "y", "z", "time", "timestamp", "t", "gps_time", "intensity", "scalar_intensity"}
    used |= {"slice", "point_source_id", "beam"}
    extras = {k: v for k, v in data.items() if k not in used}
    return _make_cloud(n, xyz, time, intensity, slice_index, beam), extras


# --------------------------------------------------------------------------------------------
# PCD


def _write_pcd(
    tmp: Path,
    cloud: Cloud,
    fields: tuple[str, ...],
    extras: Extras,
    chunk_points: int,
    progress: Progress | None,
    compress: bool,
) -> None:
    # float32 xyz where it is exact to 0.05 mm (|coordinate| < PCD_FLOAT32_LIMIT m): the format
    # PCL and open3d's legacy reader expect; georeferenced (large) coordinates stay float64.
    small = float(np.abs(cloud.xyz).max()) < PCD_FLOAT32_LIMIT
    layout = _record_layout(cloud, fields, extras, xyz_dtype="<f4" if small else "<f8")
    kinds = {"f": "F", "i": "I", "u": "U"}
    n = len(cloud)
    header = "\n".join(
        [
            "# .PCD v0.7 - Point Cloud Data file format (lasermap; time = log time in s)",
            "VERSION 0.7",
            "FIELDS " + " ".join(name for name, _, _ in layout),
            "SIZE " + " ".join(str(dt.itemsize) for _, dt, _ in layout),
            "TYPE " + " ".join(kinds[dt.kind] for _, dt, _ in layout),
            "COUNT " + " ".join("1" for _ in layout),
            f"WIDTH {n}",
            "HEIGHT 1",
            "VIEWPOINT 0 0 0 1 0 0 0",
            f"POINTS {n}",
            "DATA binary",
        ]
    )
    with tmp.open("wb") as handle:
        handle.write((header + "\n").encode("ascii"))
        _write_records(handle, layout, n, chunk_points, progress)


def _read_pcd(path: Path) -> tuple[Cloud, Extras]:
    head: dict[str, list[str]] = {}
    with path.open("rb") as handle:
        while True:
            line = handle.readline()
            if not line:
                raise InputError(f"{path}: PCD header has no DATA line")
            words = line.decode("ascii", "replace").split()
            if not words or words[0].startswith("#"):
                continue
            head[words[0].upper()] = words[1:]
            if words[0].upper() == "DATA":
                break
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
        letters = {"F": "f", "I": "i", "U": "u"}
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
            return _read_pcd_open3d(path)
    data.pop("_", None)
    return _from_columns(path, n, data)


def _read_pcd_open3d(path: Path) -> tuple[Cloud, Extras]:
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
    return _from_columns(path, n, data)


# --------------------------------------------------------------------------------------------
# E57


def _write_e57(
    tmp: Path,
    cloud: Cloud,
    fields: tuple[str, ...],
    extras: Extras,
    chunk_points: int,
    progress: Progress | None,
    compress: bool,
) -> None:
    """E57 through libE57Format (pye57's bindings): double coordinates and timeStamp.

    pye57's own ``write_scan_raw`` stores coordinates as single precision and has no time
    field, so the scan is built here from the same library nodes.
    """
    import uuid

    import pye57
    from pye57 import libe57

    tmp.unlink(missing_ok=True)  # libE57 creates the file itself
    e57 = pye57.E57(str(tmp), mode="w")
    try:
        imf = e57.image_file
        scan = libe57.StructureNode(imf)
        scan.set("guid", libe57.StringNode(imf, f"{{{uuid.uuid4()}}}"))
        scan.set("name", libe57.StringNode(imf, "lasermap cloud"))
        scan.set(
            "description",
            libe57.StringNode(
                imf,
                "lasermap export; timeStamp = log time (s); columnIndex = slice mod 65536; "
                "rowIndex = beam mod 65536",
            ),
        )
        lo = cloud.xyz.min(axis=0)
        hi = cloud.xyz.max(axis=0)
        bounds = libe57.StructureNode(imf)
        for axis, letter in enumerate("xyz"):
            bounds.set(f"{letter}Minimum", libe57.FloatNode(imf, float(lo[axis])))
            bounds.set(f"{letter}Maximum", libe57.FloatNode(imf, float(hi[axis])))
        scan.set("cartesianBounds", bounds)
        proto = libe57.StructureNode(imf)
        columns: Layout = []
        for axis, letter in enumerate("XYZ"):
            proto.set(
                f"cartesian{letter}",
                libe57.FloatNode(
                    imf, float(lo[axis]), libe57.E57_DOUBLE, float(lo[axis]), float(hi[axis])
                ),
            )
            columns.append((f"cartesian{letter}", np.dtype(np.float64), cloud.xyz[:, axis]))
        if "intensity" in fields:
            i_lo, i_hi = float(cloud.intensity.min()), float(cloud.intensity.max())
            proto.set("intensity", libe57.FloatNode(imf, i_lo, libe57.E57_SINGLE, i_lo, i_hi))
            limits = libe57.StructureNode(imf)
            limits.set("intensityMinimum", libe57.FloatNode(imf, i_lo))
            limits.set("intensityMaximum", libe57.FloatNode(imf, i_hi))
            scan.set("intensityLimits", limits)
            columns.append(("intensity", np.dtype(np.float32), cloud.intensity))
        if "time" in fields:
            t_lo, t_hi = float(cloud.time.min()), float(cloud.time.max())
            proto.set("timeStamp", libe57.FloatNode(imf, t_lo, libe57.E57_DOUBLE, t_lo, t_hi))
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
        if all(c in extras for c in ("red", "green", "blue")):
            scale = 255.0 / max(float(max(extras[c].max() for c in ("red", "green", "blue"))), 1.0)
            if scale > 1.0:
                scale = 1.0
            for c, name in (("red", "colorRed"), ("green", "colorGreen"), ("blue", "colorBlue")):
                proto.set(name, libe57.IntegerNode(imf, 0, 0, 255))
                scaled = np.clip(np.round(extras[c] * scale), 0, 255).astype(np.uint8)
                columns.append((name, np.dtype(np.uint8), scaled))
        codecs = libe57.VectorNode(imf, True)
        points = libe57.CompressedVectorNode(imf, proto, codecs)
        scan.set("points", points)
        e57.data3d.append(scan)
        capacity = max(1, min(int(chunk_points), len(cloud)))
        arrays = {name: np.empty(capacity, dt) for name, dt, _ in columns}
        buffers = libe57.VectorSourceDestBuffer()
        for name, _, _ in columns:
            buffers.append(libe57.SourceDestBuffer(imf, name, arrays[name], capacity, True, True))
        writer = points.writer(buffers)
        for part in _chunks(len(cloud), capacity):
            m = part.stop - part.start
            for name, _, column in columns:
                arrays[name][:m] = column[part].astype(arrays[name].dtype, copy=False)
            writer.write(m)
            if progress is not None:
                progress(m)
        writer.close()
    finally:
        e57.close()


def _read_e57(path: Path) -> tuple[Cloud, Extras]:
    import pye57
    from pye57 import libe57

    e57 = pye57.E57(str(path), mode="r")
    clouds: list[Cloud] = []
    colours: list[NDArray[Any]] = []
    try:
        for index in range(e57.scan_count):
            header = e57.get_header(index)
            n = int(header.point_count)
            available = set(header.point_fields)
            wanted = {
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
            if not {"cartesianX", "cartesianY", "cartesianZ"} <= available:
                raise InputError(f"{path}: scan {index} has no cartesian coordinates")
            arrays = {k: np.empty(n, dt) for k, dt in wanted.items() if k in available}
            buffers = libe57.VectorSourceDestBuffer()
            for name, arr in arrays.items():
                buffers.append(libe57.SourceDestBuffer(e57.image_file, name, arr, n, True, True))
            if n:
                reader = header.points.reader(buffers)
                reader.read()
                reader.close()
            xyz = np.column_stack([arrays[f"cartesian{c}"] for c in "XYZ"])
            if header.has_pose():
                xyz = e57.to_global(xyz, header.rotation, header.translation)
            keep = (
                arrays["cartesianInvalidState"] == 0
                if "cartesianInvalidState" in arrays
                else np.ones(n, bool)
            )
            clouds.append(
                _make_cloud(
                    n,
                    xyz,
                    arrays.get("timeStamp"),
                    arrays.get("intensity"),
                    arrays.get("columnIndex"),
                    arrays.get("rowIndex"),
                ).select(keep)
            )
            if all(c in arrays for c in ("colorRed", "colorGreen", "colorBlue")):
                rgb = np.column_stack([arrays[c] for c in ("colorRed", "colorGreen", "colorBlue")])
                colours.append(rgb[keep].astype(np.uint8))
    finally:
        e57.close()
    cloud = Cloud.concatenate(clouds)
    extras: Extras = {}
    if colours and len(colours) == len(clouds):
        rgb = np.concatenate(colours)
        extras = {"red": rgb[:, 0], "green": rgb[:, 1], "blue": rgb[:, 2]}
    return cloud, extras


# --------------------------------------------------------------------------------------------
# streaming writer (added for the unwind stage: clouds larger than memory)


class CloudWriter:
    """Write a cloud chunk by chunk, atomically: ``with CloudWriter(path) as w: w.write(c)``.

    LAS/LAZ and PLY stream (memory bounded by one chunk); PCD and E57 gather the chunks and
    write them with `write_cloud` on close. The file appears under ``path`` only when the block
    ends without an exception, and an empty cloud is an `ExportError`.

    Streaming fixes some choices at the first chunk: the LAS xyz offsets (floor of its minimum:
    any later point within ±214 km still fits at 0.1 mm); the LAS intensity scale
    (``intensity_scale``, else 1 for integer intensities in [0, 65535], else 65535 / (2·max of
    the first chunk), later values clipped to 65535); and whether LAS carries the int64 ``slice``
    extra bytes (``slice_extra``; None: yes, as the slice count is not known in advance).
    PLY stores ``slice`` as int32.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        fields: Sequence[str] = DEFAULT_FIELDS,
        intensity_scale: float | None = None,
        slice_extra: bool | None = None,
    ) -> None:
        self.path = Path(path)
        self.format = cloud_format(self.path)
        self.fields = _check_fields(fields)
        self.intensity_scale = intensity_scale
        self.slice_extra = True if slice_extra is None else bool(slice_extra)
        self.points = 0
        self._stack: Any = None
        self._tmp: Path | None = None
        self._handle: Any = None
        self._las: Any = None
        self._header: Any = None
        self._ply_dtype: np.dtype[Any] | None = None
        self._ply_count_at = 0
        self._gathered: list[Cloud] = []

    def __enter__(self) -> CloudWriter:
        import contextlib

        self._stack = contextlib.ExitStack()
        try:
            self._tmp = self._stack.enter_context(atomic_path(self.path))
        except BaseException:
            self._stack.close()
            raise
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        assert self._stack is not None
        try:
            if exc_type is None:
                self._finish()
        except BaseException as err:
            self._close_handles()
            self._stack.__exit__(type(err), err, err.__traceback__)  # removes the temporary
            raise
        self._close_handles()
        self._stack.__exit__(exc_type, exc, tb)

    def _close_handles(self) -> None:
        for attr in ("_las", "_handle"):
            handle = getattr(self, attr)
            if handle is not None:
                setattr(self, attr, None)
                try:
                    handle.close()
                except Exception:  # already failing: the temporary file is removed anyway
                    logger.debug("closing %s failed", self.path, exc_info=True)

    def write(self, cloud: Cloud) -> None:
        """Append ``cloud``'s points (an empty cloud is ignored)."""
        if self._tmp is None:
            raise ExportError("CloudWriter.write outside its 'with' block")
        if len(cloud) == 0:
            return
        check_cloud(cloud)
        try:
            if self.format in ("las", "laz"):
                self._write_las_chunk(cloud)
            elif self.format == "ply":
                self._write_ply_chunk(cloud)
            else:
                self._gathered.append(cloud)
        except (ExportError, InputError):
            raise
        except OSError as err:
            raise ExportError(f"cannot write {self.path}: {err.strerror or err}") from err
        except Exception as err:
            raise ExportError(f"cannot write {self.path}: {_one_line(err)}") from err
        self.points += len(cloud)

    def _write_las_chunk(self, cloud: Cloud) -> None:
        slice_extra = "slice" in self.fields and self.slice_extra
        if self._las is None:
            _, offsets = _las_scale_offset(cloud.xyz)
            if self.intensity_scale is None:
                scale = las_intensity_scale(cloud.intensity)
                self.intensity_scale = scale if scale == 1.0 else scale / 2.0
            self._header, _ = _las_header(
                np.full(3, LAS_SCALE),
                offsets,
                self.fields,
                intensity_scale=self.intensity_scale,
                slice_extra=slice_extra,
                extras={},
            )
            assert self._tmp is not None
            self._las = _open_las(self._tmp, self._header, self.format == "laz")
        assert self.intensity_scale is not None
        record = _las_record(
            self._header,
            cloud,
            self.fields,
            intensity_scale=self.intensity_scale,
            slice_extra=slice_extra,
            extras={},
        )
        self._las.write_points(record)

    def _write_ply_chunk(self, cloud: Cloud) -> None:
        layout = _record_layout(cloud, self.fields, {})
        layout = [(n, np.dtype("<i4") if n == "slice" else dt, c) for n, dt, c in layout]
        if self._handle is None:
            assert self._tmp is not None
            self._handle = self._tmp.open("wb")
            lines = ["ply", "format binary_little_endian 1.0", "comment generated by lasermap"]
            lines.append("comment time: log time in seconds; slice: scanner slice index")
            head = "\n".join(lines) + "\n"
            self._ply_count_at = len(head.encode("ascii")) + len("element vertex ")
            props = [f"property {_PLY_NAMES[dt.str.lstrip('<>|=')]} {n}" for n, dt, _ in layout]
            head += "element vertex " + " " * 20 + "\n" + "\n".join(props) + "\nend_header\n"
            self._handle.write(head.encode("ascii"))
            self._ply_dtype = np.dtype([(n, dt) for n, dt, _ in layout])
        assert self._ply_dtype is not None
        block = np.empty(len(cloud), self._ply_dtype)
        for name, _, column in layout:
            block[name] = column
        self._handle.write(block.tobytes())

    def _finish(self) -> None:
        if self.points == 0:
            raise ExportError("the cloud is empty: nothing to export")
        if self.format in ("las", "laz"):
            self._las.close()
            self._las = None
        elif self.format == "ply":
            self._handle.seek(self._ply_count_at)
            self._handle.write(f"{self.points:<20d}".encode("ascii"))
            self._handle.close()
            self._handle = None
        else:
            assert self._tmp is not None
            cloud = Cloud.concatenate(self._gathered)
            self._gathered = []
            writer = _write_pcd if self.format == "pcd" else _write_e57
            try:
                writer(self._tmp, cloud, self.fields, {}, 2_000_000, None, False)
            except (ExportError, OSError):
                raise
            except Exception as err:
                raise ExportError(f"cannot write {self.path}: {_one_line(err)}") from err


def _laz_backend() -> Any:
    """lazrs with its multi-threaded compressor when available (chunks compress in parallel)."""
    import laspy

    available = laspy.LazBackend.detect_available()
    if laspy.LazBackend.LazrsParallel in available:
        return laspy.LazBackend.LazrsParallel
    return laspy.LazBackend.Lazrs
