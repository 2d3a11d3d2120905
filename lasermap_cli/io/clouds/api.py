"""Whole clouds in one call: `write_cloud` and `read_cloud_fields`, dispatched by extension."""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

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

__all__ = ["read_cloud", "read_cloud_fields", "write_cloud"]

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
