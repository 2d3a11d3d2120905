"""3D occupancy grids on disk: OctoMap ``.bt``, a documented ``.npz`` and a PLY of centres.

- ``STEM.bt``: OctoMap's binary tree (``octomap_server``, ``octovis`` and the ROS tools open
  it), written through `pyoctomap`. OctoMap's binary format keeps one bit of state per leaf
  (free or occupied), so each known voxel is inserted once as a hit or a miss at the grid's
  resolution; the log-odds are in the ``.npz``.
- ``STEM.npz`` (numpy, compressed): ``state`` int8 (NX, NY, NZ) with −1 unknown, 0 free,
  1 occupied; ``log_odds`` float32 of the same shape; ``origin`` (3,) the corner of voxel
  (0, 0, 0) and ``resolution`` (m). Voxel (i, j, k) spans origin + (i, j, k)·resolution to one
  voxel beyond, in the map frame.
- ``STEM_occupied.ply``: binary little-endian PLY of the occupied voxels' centres (float32 x,
  y, z), for any point-cloud viewer.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from lasermap_cli.errors import ExportError, InputError
from lasermap_cli.io.atomic import atomic_path, atomic_write_bytes
from lasermap_cli.maps.occupancy3d import FREE, OCCUPIED, VoxelGrid

__all__ = ["read_voxels_npz", "write_octomap", "write_voxel_centres", "write_voxels_npz"]


def write_voxels_npz(path: str | os.PathLike[str], grid: VoxelGrid) -> Path:
    """The grid as STEM.npz (see the module docstring); returns the path."""
    final = Path(path)
    with atomic_path(final) as tmp, tmp.open("wb") as fh:
        np.savez_compressed(
            fh,
            state=grid.state,
            log_odds=grid.log_odds,
            origin=np.array(grid.origin, np.float64),
            resolution=np.float64(grid.resolution),
        )
    return final


def read_voxels_npz(path: str | os.PathLike[str]) -> VoxelGrid:
    """A grid written by `write_voxels_npz`."""
    try:
        with np.load(Path(path)) as data:
            origin = tuple(float(v) for v in data["origin"])
            return VoxelGrid(
                state=np.asarray(data["state"], np.int8),
                log_odds=np.asarray(data["log_odds"], np.float32),
                resolution=float(data["resolution"]),
                origin=(origin[0], origin[1], origin[2]),
            )
    except (OSError, KeyError, ValueError) as err:
        raise InputError(f"cannot read voxel grid {path}: {err}") from err


def write_voxel_centres(path: str | os.PathLike[str], grid: VoxelGrid) -> Path:
    """The occupied voxels' centres as a binary PLY; returns the path."""
    xyz = grid.centres(grid.state == OCCUPIED).astype("<f4")
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment lasermap occupied voxel centres, "
        f"{grid.resolution:g} m\nelement vertex {len(xyz)}\nproperty float x\n"
        "property float y\nproperty float z\nend_header\n"
    ).encode("ascii")
    return atomic_write_bytes(path, header + xyz.tobytes())


def write_octomap(path: str | os.PathLike[str], grid: VoxelGrid) -> Path:
    """The grid as an OctoMap binary tree (``.bt``); `ExportError` without pyoctomap."""
    try:
        import pyoctomap
    except ImportError as err:
        raise ExportError("writing an OctoMap .bt needs pyoctomap (pip install pyoctomap)") from err
    tree = pyoctomap.OcTree(float(grid.resolution))
    for state, occupied in ((FREE, False), (OCCUPIED, True)):
        centres = grid.centres(grid.state == state)
        if len(centres):
            tree.updateNodes(centres, occupied, lazy_eval=True)
    tree.updateInnerOccupancy()
    final = Path(path)
    with atomic_path(final, suffix=".bt") as tmp:
        if not tree.writeBinary(str(tmp)):
            raise ExportError(f"cannot write {final}: OctoMap refused the file")
    return final
