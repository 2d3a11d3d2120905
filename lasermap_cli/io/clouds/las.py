"""LAS 1.4 and LAZ (the same records, compressed with lazrs): one module, compression a flag.

Written as point format 6 (7 when the extras carry red/green/blue):

- xyz — X/Y/Z int32 with scale `LAS_SCALE` (0.0001 m; widened by decades where an extent would
  overflow int32) and offset floor(min) per axis, stated in the header.
- intensity — uint16 = round(intensity · scale), clipped to [0, 65535]: intensities that are all
  integers in [0, 65535] (e.g. read from a LAS file) are stored as they are (scale 1), otherwise
  ``scale = 65535 / max(intensity)`` (`las_intensity_scale`).
- time — gps_time = log time in s.
- slice — point_source_id = slice mod 65536, plus extra bytes ``slice`` (int64) when it wraps.
- beam — extra bytes ``beam`` (int32).
- extras — the standard dimension of that name, else extra bytes of their own type.

The scales and the fields are stated in a VLR (user id ``lasermap``, record 1, a JSON document);
reading undoes the intensity scale (files without the VLR give the raw uint16 as float). Reading
accepts any point format and also returns classification, returns, user data, RGB and the
extra bytes as extras.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.cloud import Cloud
from lasermap_cli.errors import ExportError, InputError
from lasermap_cli.geometry.bounds import column_max, column_min
from lasermap_cli.io.clouds.base import (
    RGB,
    ChunkWriter,
    Extras,
    Progress,
    StreamOptions,
    chunks,
    has_rgb,
)

if TYPE_CHECKING:
    import laspy

__all__ = ["LAS_SCALE", "LasFormat", "las_intensity_scale", "laz_backend"]

logger = logging.getLogger(__name__)

LAS_SCALE = 0.0001  # metres per LAS integer unit (sub-millimetre)
LAS_POINT_FORMAT = 6  # LAS 1.4: gps_time, intensity, point_source_id, 16-bit returns
LAS_POINT_FORMAT_RGB = 7  # the same plus red/green/blue, used when the extras carry colours
READ_CHUNK_POINTS = 2_000_000  # points decoded at a time when reading
_INT32_UNITS = 2_000_000_000  # the most scaled units an axis may span (int32, with a margin)
_VLR_USER = "lasermap"
_VLR_RECORD = 1
# LAS fields carried as extras when read (besides those mapped onto Cloud).
_LAS_EXTRA_DIMS = (
    "classification",
    "return_number",
    "number_of_returns",
    "user_data",
    *RGB,
)


def las_intensity_scale(intensity: NDArray[np.float32]) -> float:
    """The scale from float intensity onto LAS uint16 (see the module docstring)."""
    if len(intensity) == 0:
        return 1.0
    lo = float(np.min(intensity))
    hi = float(np.max(intensity))
    if lo >= 0.0 and hi <= 65535.0 and np.all(intensity == np.round(intensity)):
        return 1.0
    if hi <= 0.0:
        return 1.0
    return 65535.0 / hi


@dataclass(frozen=True)
class _Scaling:
    """How one file maps the cloud onto LAS integers, fixed before the first record."""

    scales: NDArray[np.float64]  # metres per unit, per axis
    offsets: NDArray[np.float64]  # metres, per axis
    intensity_scale: float
    slice_extra: bool  # the int64 ``slice`` extra bytes are written


@dataclass(frozen=True)
class LasFormat:
    """LAS 1.4, or LAZ when ``compress``."""

    compress: bool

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
        scales, offsets = _scale_offset(cloud.xyz)
        wraps = "slice" in fields and (
            int(cloud.slice_index.min()) < 0 or int(cloud.slice_index.max()) > 65535
        )
        scaling = _Scaling(
            scales,
            offsets,
            las_intensity_scale(cloud.intensity) if "intensity" in fields else 1.0,
            wraps,
        )
        header, extra_names = _header(scaling, fields, extras)
        with _open(path, header, self.compress) as writer:
            for part in chunks(len(cloud), chunk_points):
                record = _record(
                    header,
                    cloud.select(np.arange(part.start, part.stop)),
                    fields,
                    scaling,
                    {name: extras[name][part] for name in extra_names},
                )
                writer.write_points(record)
                if progress is not None:
                    progress(part.stop - part.start)

    def chunk_writer(self, path: Path, options: StreamOptions) -> ChunkWriter:
        return _LasChunks(path, options, compress=self.compress)

    def read(self, path: Path) -> tuple[Cloud, Extras]:
        return _read(path)


class _LasChunks:
    """Streamed LAS/LAZ: the header is fixed by the first chunk (see `CloudWriter`)."""

    def __init__(self, path: Path, options: StreamOptions, *, compress: bool) -> None:
        self._path = path
        self._options = options
        self._compress = compress
        self._header: laspy.LasHeader | None = None
        self._scaling: _Scaling | None = None
        self._writer: laspy.LasWriter | None = None

    def write(self, cloud: Cloud) -> None:
        fields = self._options.fields
        if self._writer is None:
            _, offsets = _scale_offset(cloud.xyz)
            intensity_scale = self._options.intensity_scale
            if intensity_scale is None:
                scale = las_intensity_scale(cloud.intensity)
                intensity_scale = scale if scale == 1.0 else scale / 2.0
            slice_extra = "slice" in fields and self._options.slice_extra
            self._scaling = _Scaling(np.full(3, LAS_SCALE), offsets, intensity_scale, slice_extra)
            self._header, _ = _header(self._scaling, fields, {})
            self._writer = _open(self._path, self._header, self._compress)
        assert self._scaling is not None
        self._writer.write_points(_record(self._header, cloud, fields, self._scaling, {}))

    def finish(self) -> None:
        assert self._writer is not None
        self._writer.close()
        self._writer = None

    def close(self) -> None:
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.close()


def _scale_offset(xyz: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """`LAS_SCALE` (widened where needed) and floor(min) per axis."""
    lo = column_min(xyz)
    hi = column_max(xyz)
    offsets = np.floor(lo)
    scales = np.full(3, LAS_SCALE)
    # widen the scale by decades where the extent would overflow int32 (> 214 km at 0.1 mm)
    for axis in range(3):
        while (hi[axis] - offsets[axis]) / scales[axis] > _INT32_UNITS:
            scales[axis] *= 10.0
    return scales, offsets


def _header(
    scaling: _Scaling, fields: tuple[str, ...], extras: Extras
) -> tuple[laspy.LasHeader, list[str]]:
    """LAS 1.4 header (point format 6, 7 with RGB) with the field scaling in a lasermap VLR;
    also the names of the ``extras`` columns it carries."""
    import laspy

    header = laspy.LasHeader(
        point_format=LAS_POINT_FORMAT_RGB if has_rgb(extras) else LAS_POINT_FORMAT, version="1.4"
    )
    header.scales = scaling.scales
    header.offsets = scaling.offsets
    header.generating_software = "lasermap"
    header.system_identifier = "lasermap export"
    standard = set(header.point_format.dimension_names)
    if scaling.slice_extra:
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
        "intensity_scale": scaling.intensity_scale,
        "intensity": "las = round(intensity * intensity_scale), clipped to [0, 65535]",
        "gps_time": "log time in seconds",
        "point_source_id": "scanner slice index mod 65536",
        "xyz_scale_m": [float(v) for v in scaling.scales],
        "xyz_offset_m": [float(v) for v in scaling.offsets],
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


def _record(
    header: laspy.LasHeader,
    cloud: Cloud,
    fields: tuple[str, ...],
    scaling: _Scaling,
    extras: Extras,
) -> laspy.ScaleAwarePointRecord:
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
        value = np.round(cloud.intensity.astype(np.float64) * scaling.intensity_scale)
        record.intensity = np.clip(value, 0, 65535).astype(np.uint16)
    if "time" in fields:
        record.gps_time = cloud.time
    if "slice" in fields:
        record.point_source_id = (cloud.slice_index % 65536).astype(np.uint16)
        if scaling.slice_extra:
            record["slice"] = cloud.slice_index
    if "beam" in fields:
        record["beam"] = cloud.beam_index
    for name, values in extras.items():
        record[name] = values
    return record


def _open(path: Path, header: laspy.LasHeader, compress: bool) -> laspy.LasWriter:
    import laspy

    kwargs: dict[str, Any] = {"laz_backend": laz_backend()} if compress else {}
    return laspy.open(path, mode="w", header=header, do_compress=compress, **kwargs)


def laz_backend() -> laspy.LazBackend:
    """lazrs with its multi-threaded codec when available (chunks compress and decompress in
    parallel: reading the paper survey's cloud 3.2 -> 2.8 s)."""
    import laspy

    available = laspy.LazBackend.detect_available()
    if laspy.LazBackend.LazrsParallel in available:
        return laspy.LazBackend.LazrsParallel
    return laspy.LazBackend.Lazrs


def _lasermap_meta(header: laspy.LasHeader) -> dict[str, Any]:
    """The JSON document of our VLR ({} for other files or an unreadable one)."""
    meta: dict[str, Any] = {}
    for vlr in header.vlrs:
        if vlr.user_id == _VLR_USER and vlr.record_id == _VLR_RECORD:
            try:
                meta = json.loads(bytes(vlr.record_data).decode())
            except (ValueError, UnicodeDecodeError, AttributeError):
                meta = {}
    return meta


def _read(path: Path) -> tuple[Cloud, Extras]:
    """Stream a LAS/LAZ file in chunks into preallocated arrays (no second full copy)."""
    import laspy

    with laspy.open(path, laz_backend=laz_backend()) as reader:
        header = reader.header
        n = int(header.point_count)
        names = set(header.point_format.dimension_names)
        extra_dims = set(header.point_format.extra_dimension_names)
        meta = _lasermap_meta(header)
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
        for points in reader.chunk_iterator(READ_CHUNK_POINTS):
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
