"""The cloud formats by file extension: the one place a new format is added.

An explicit dict (no discovery): `write_cloud`, `read_cloud_fields` and `CloudWriter` all pick
their format here, and `CLOUD_FORMATS` (in this order) is what error messages list.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

from lasermap_cli.errors import ExportError
from lasermap_cli.io.clouds.base import CloudFormat
from lasermap_cli.io.clouds.e57 import E57Format
from lasermap_cli.io.clouds.las import LasFormat
from lasermap_cli.io.clouds.pcd import PcdFormat
from lasermap_cli.io.clouds.ply import PlyFormat

__all__ = ["CLOUD_FORMATS", "FORMATS", "cloud_format", "known_suffixes"]

logger = logging.getLogger(__name__)

FORMATS: dict[str, CloudFormat] = {
    "laz": LasFormat(compress=True),
    "las": LasFormat(compress=False),
    "ply": PlyFormat(),
    "pcd": PcdFormat(),
    "e57": E57Format(),
}
CLOUD_FORMATS: tuple[str, ...] = tuple(FORMATS)


def known_suffixes() -> str:
    """``.laz, .las, ...``: the known extensions, for error messages."""
    return ", ".join(f".{f}" for f in CLOUD_FORMATS)


def cloud_format(path: str | os.PathLike[str]) -> str:
    """The format name (``laz``, ``las``, ``ply``, ``pcd``, ``e57``) from ``path``'s extension."""
    suffix = Path(path).suffix.lower().lstrip(".")
    if suffix not in FORMATS:
        raise ExportError(
            f"unknown cloud format '{Path(path).suffix or Path(path).name}' "
            f"(known: {known_suffixes()})"
        )
    return suffix
