"""Point cloud files: LAS 1.4 / LAZ, binary PLY, binary PCD and E57, written atomically in chunks.

`write_cloud` and `read_cloud_fields` (`read_cloud`: the cloud only) take a whole cloud;
`CloudWriter` streams one chunk at a time, `read_point_chunks` reads xyz and time in chunks.
The format follows the extension (`CLOUD_FORMATS`).
Besides xyz, ``fields`` picks the attributes written (`CLOUD_FIELDS`: intensity, time, slice,
beam); extras are further per-point fields (LAS dimensions or extra bytes, PLY/PCD properties,
E57 colours), and reading returns those a file carries so conversions keep them. Attributes a
file lacks are zero. How each format stores each field is in its module's docstring.

Layout: `base` (the `CloudFormat` / `ChunkWriter` interface, the shared checks), `las` (LAS and
LAZ), `ply`, `pcd`, `e57`, `columns` (the record layout PLY and PCD share), `registry` (extension
→ format), `api` (the whole-cloud calls), `writer` (`CloudWriter`). A new format is a module
with a class implementing `CloudFormat` (one that cannot append streams through
`GatheredChunks`), added to `registry.FORMATS`.
"""

from __future__ import annotations

from lasermap_cli.io.clouds.api import (
    read_cloud,
    read_cloud_fields,
    read_point_chunks,
    write_cloud,
)
from lasermap_cli.io.clouds.base import CLOUD_FIELDS, DEFAULT_FIELDS, check_cloud
from lasermap_cli.io.clouds.las import LAS_SCALE, las_intensity_scale
from lasermap_cli.io.clouds.pcd import PCD_FLOAT32_LIMIT
from lasermap_cli.io.clouds.registry import CLOUD_FORMATS, cloud_format
from lasermap_cli.io.clouds.writer import CloudWriter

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
    "read_point_chunks",
    "write_cloud",
]
