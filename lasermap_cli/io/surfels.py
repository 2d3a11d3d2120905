"""Surfel maps as PLY: binary little endian, one ``vertex`` element, one vertex per surfel.

Properties, in this order (map frame, metres):

==============================  =======  ==================================================
``x y z``                       double   the surfel's mean μ
``nx ny nz``                    float    unit normal (smallest eigenvector of Σ), facing the
                                         sensors that saw the voxel
``cov_xx cov_xy cov_xz``        float    the points' covariance Σ (population), m²
``cov_yy cov_yz cov_zz``
``count``                       uint     points in the voxel
``planarity``                   float    (λ₂ − λ₁) / λ₃ of Σ's eigenvalues λ₁ ≤ λ₂ ≤ λ₃
``view_mask``                   uint     view-direction bits (`lasermap_cli.surfels.views`:
                                         bit e·8 + a for azimuth sector a of 8, elevation band e
                                         of 4 in sin(elevation), direction surfel → sensor)
``voxel_i voxel_j voxel_k``     int      the voxel, ``floor(p / voxel_size)``
==============================  =======  ==================================================

The header's comments carry ``voxel_size`` (m). ``open3d.io.read_point_cloud`` reads the means
as points and ``nx ny nz`` as normals (it skips the other properties); `read_surfels` reads it
all back (any property order and numeric type, binary or ASCII).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.errors import ExportError, InputError
from lasermap_cli.io.atomic import atomic_path
from lasermap_cli.io.clouds.base import write_errors
from lasermap_cli.io.clouds.ply import PLY_TYPES, parse_header
from lasermap_cli.surfels import SurfelMap

__all__ = ["SURFEL_PROPERTIES", "read_surfels", "write_surfels"]

#: (property, numpy type) of a surfel vertex, in file order
SURFEL_PROPERTIES: tuple[tuple[str, str], ...] = (
    ("x", "<f8"),
    ("y", "<f8"),
    ("z", "<f8"),
    ("nx", "<f4"),
    ("ny", "<f4"),
    ("nz", "<f4"),
    ("cov_xx", "<f4"),
    ("cov_xy", "<f4"),
    ("cov_xz", "<f4"),
    ("cov_yy", "<f4"),
    ("cov_yz", "<f4"),
    ("cov_zz", "<f4"),
    ("count", "<u4"),
    ("planarity", "<f4"),
    ("view_mask", "<u4"),
    ("voxel_i", "<i4"),
    ("voxel_j", "<i4"),
    ("voxel_k", "<i4"),
)
_PLY_NAMES = {"<f8": "double", "<f4": "float", "<u4": "uint", "<i4": "int"}
_COV = ("cov_xx", "cov_xy", "cov_xz", "cov_yy", "cov_yz", "cov_zz")
_CHUNK = 1_000_000  # surfels packed at a time (bounds the write buffer)


def _header(surfels: SurfelMap) -> bytes:
    lines = [
        "ply",
        "format binary_little_endian 1.0",
        "comment lasermap surfel map (see lasermap_cli/io/surfels.py)",
        f"comment voxel_size {surfels.voxel_size!r}",
        f"element vertex {len(surfels)}",
        *(f"property {_PLY_NAMES[t]} {name}" for name, t in SURFEL_PROPERTIES),
        "end_header",
    ]
    return ("\n".join(lines) + "\n").encode("ascii")


def write_surfels(path: str | os.PathLike[str], surfels: SurfelMap) -> Path:
    """Write ``surfels`` to ``path`` as binary PLY (module docstring), atomically."""
    path = Path(path)
    if len(surfels) == 0:
        raise ExportError(f"no surfels to write to {path}")
    if path.is_dir():
        raise ExportError(f"cannot write {path}: it is a folder")
    dtype = np.dtype(list(SURFEL_PROPERTIES))
    columns: dict[str, NDArray[Any]] = {
        "x": surfels.mean[:, 0],
        "y": surfels.mean[:, 1],
        "z": surfels.mean[:, 2],
        "nx": surfels.normal[:, 0],
        "ny": surfels.normal[:, 1],
        "nz": surfels.normal[:, 2],
        **{name: surfels.covariance[:, i] for i, name in enumerate(_COV)},
        "count": surfels.count,
        "planarity": surfels.planarity,
        "view_mask": surfels.view_mask,
        "voxel_i": surfels.index[:, 0],
        "voxel_j": surfels.index[:, 1],
        "voxel_k": surfels.index[:, 2],
    }
    with write_errors(path), atomic_path(path) as tmp, tmp.open("wb") as handle:
        handle.write(_header(surfels))
        for start in range(0, len(surfels), _CHUNK):
            part = slice(start, min(start + _CHUNK, len(surfels)))
            record = np.empty(part.stop - part.start, dtype)
            for name, values in columns.items():
                record[name] = values[part]
            handle.write(record.tobytes())
    return path


def read_surfels(path: str | os.PathLike[str]) -> SurfelMap:
    """A surfel map written by `write_surfels` (or any PLY with the same properties)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"surfel map not found: {path}")
    with path.open("rb") as handle:
        fmt, elements = parse_header(handle, path)
        voxel_size = _voxel_size(path)
        if not elements or elements[0][0] != "vertex":
            raise InputError(f"{path}: PLY file has no leading vertex element")
        _, n, props = elements[0]
        names = [p[0] for p in props]
        if missing := [name for name, _ in SURFEL_PROPERTIES if name not in names]:
            raise InputError(f"{path}: not a surfel map (no {', '.join(missing)} properties)")
        if any(p[1] is not None for p in props):
            raise InputError(f"{path}: list properties are not supported in a surfel map")
        try:
            types = [PLY_TYPES[p[2]] for p in props]
        except KeyError as err:
            raise InputError(f"{path}: unknown PLY property type {err}") from err
        if fmt == "ascii":
            table = np.loadtxt(handle, max_rows=n, ndmin=2) if n else np.zeros((0, len(props)))
            data = {name: table[:, i] for i, name in enumerate(names)}
        elif fmt in ("binary_little_endian", "binary_big_endian"):
            order = "<" if fmt == "binary_little_endian" else ">"
            dtype = np.dtype([(name, order + t) for name, t in zip(names, types, strict=True)])
            raw = np.fromfile(handle, dtype=dtype, count=n)
            if len(raw) != n:
                raise InputError(f"{path}: truncated PLY ({len(raw)} of {n} surfels)")
            data = {name: raw[name] for name in names}
        else:
            raise InputError(f"{path}: unknown PLY format '{fmt}'")

    def col(*keys: str) -> NDArray[np.float64]:
        return np.column_stack([np.asarray(data[k], np.float64) for k in keys]).reshape(n, -1)

    return SurfelMap(
        voxel_size=voxel_size,
        index=col("voxel_i", "voxel_j", "voxel_k").astype(np.int64),
        mean=col("x", "y", "z"),
        covariance=col(*_COV),
        normal=col("nx", "ny", "nz"),
        planarity=col("planarity")[:, 0],
        count=np.asarray(data["count"], np.int64),
        view_mask=np.asarray(data["view_mask"], np.uint32),
    )


def _voxel_size(path: Path) -> float:
    """The ``comment voxel_size`` of the header."""
    with path.open("rb") as handle:
        for line in handle:
            words = line.decode("ascii", "replace").split()
            if words[:2] == ["comment", "voxel_size"] and len(words) == 3:
                try:
                    value = float(words[2])
                except ValueError:
                    break
                if value > 0:
                    return value
                break
            if words[:1] == ["end_header"]:
                break
    raise InputError(f"{path}: not a surfel map (no 'comment voxel_size' in the header)")
