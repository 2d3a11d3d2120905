"""Whole clouds in one call (`write_cloud`, `read_cloud_fields`, dispatched by extension), and
`read_point_chunks`: xyz and time in bounded chunks, for a pass that never holds the cloud."""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.cloud import Cloud
from lasermap_cli.errors import InputError
from lasermap_cli.io.atomic import atomic_path
from lasermap_cli.io.clouds.base import (
    DEFAULT_FIELDS,
    WRITE_CHUNK_POINTS,
    Extras,
    Progress,
    check_cloud,
    check_extras,
    check_fields,
    one_line,
    write_errors,
)
from lasermap_cli.io.clouds.registry import FORMATS, cloud_format, known_suffixes

__all__ = ["read_cloud", "read_cloud_fields", "read_point_chunks", "write_cloud"]

logger = logging.getLogger(__name__)


def write_cloud(
    path: str | os.PathLike[str],
    cloud: Cloud,
    *,
    fields: Sequence[str] = DEFAULT_FIELDS,
    chunk_points: int = WRITE_CHUNK_POINTS,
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
    chosen = check_fields(fields)
    check_cloud(cloud)
    extra = check_extras(extras, len(cloud))
    with write_errors(path), atomic_path(path) as tmp:
        FORMATS[fmt].write(
            tmp, cloud, fields=chosen, extras=extra, chunk_points=chunk_points, progress=progress
        )
    logger.debug("wrote %d points to %s", len(cloud), path)
    return path


def read_cloud(path: str | os.PathLike[str]) -> Cloud:
    """Read a LAS/LAZ, PLY, PCD or E57 file into a `Cloud` (missing attributes are zero)."""
    return read_cloud_fields(path)[0]


def read_cloud_fields(path: str | os.PathLike[str]) -> tuple[Cloud, Extras]:
    """Read a cloud file; also return its other per-point fields by name (possibly empty).

    Raises `InputError` for a missing file, an unknown extension or an unreadable file.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"cloud file not found: {path}")
    suffix = path.suffix.lower().lstrip(".")
    if suffix not in FORMATS:
        raise InputError(
            f"{path}: unknown cloud format '{path.suffix}' (known: {known_suffixes()})"
        )
    try:
        return FORMATS[suffix].read(path)
    except InputError:
        raise
    except Exception as err:  # library errors (laspy, open3d, libE57) become one line
        raise InputError(
            f"{path}: not a readable {suffix.upper()} cloud ({one_line(err)})"
        ) from err


def read_point_chunks(
    path: str | os.PathLike[str], chunk_points: int = 2_000_000
) -> Iterator[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """xyz (M, 3) and time (M,) of a cloud file, at most ``chunk_points`` at a time.

    LAS/LAZ are decoded chunk by chunk (memory bounded by the chunk); other formats are read
    whole and then handed out in slices. Raises `InputError` as `read_cloud_fields` does.
    """
    path = Path(path)
    suffix = path.suffix.lower().lstrip(".")
    if suffix not in ("las", "laz") or not path.is_file():
        cloud = read_cloud(path)
        for start in range(0, len(cloud), max(int(chunk_points), 1)):
            part = slice(start, start + max(int(chunk_points), 1))
            yield cloud.xyz[part], cloud.time[part]
        return
    import laspy

    from lasermap_cli.io.clouds.las import laz_backend

    try:
        with laspy.open(path, laz_backend=laz_backend()) as reader:
            has_time = "gps_time" in set(reader.header.point_format.dimension_names)
            for points in reader.chunk_iterator(max(int(chunk_points), 1)):
                xyz = np.column_stack(
                    [np.asarray(points.x), np.asarray(points.y), np.asarray(points.z)]
                ).astype(np.float64, copy=False)
                time = np.asarray(points.gps_time, np.float64) if has_time else np.zeros(len(xyz))
                yield xyz, time
    except InputError:
        raise
    except (OSError, ValueError, laspy.errors.LaspyException) as err:
        raise InputError(
            f"{path}: not a readable {suffix.upper()} cloud ({one_line(err)})"
        ) from err
