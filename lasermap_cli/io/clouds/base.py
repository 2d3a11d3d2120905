"""What every cloud format implements, and the checks and helpers the formats share.

A format reads a whole file, writes a whole cloud in chunks, and opens a `ChunkWriter` that
`CloudWriter` feeds one chunk at a time. Formats that cannot append hand their chunks to
`GatheredChunks`, which writes them whole when the file is finished.
"""

from __future__ import annotations

import contextlib
import logging
import re
import shutil
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.cloud import Cloud
from lasermap_cli.errors import ExportError
from lasermap_cli.io.atomic import output_error

__all__ = [
    "CLOUD_FIELDS",
    "DEFAULT_FIELDS",
    "RGB",
    "WRITE_CHUNK_POINTS",
    "ChunkWriter",
    "CloudFormat",
    "Extras",
    "GatheredChunks",
    "Progress",
    "StreamOptions",
    "check_cloud",
    "check_extras",
    "check_fields",
    "chunks",
    "has_rgb",
    "make_cloud",
    "one_line",
    "write_errors",
]

logger = logging.getLogger(__name__)

CLOUD_FIELDS: tuple[str, ...] = ("intensity", "time", "slice", "beam")
DEFAULT_FIELDS: tuple[str, ...] = ("intensity", "time", "slice")
WRITE_CHUNK_POINTS = 2_000_000  # points per chunk where the caller names none (bounds memory)
RGB: tuple[str, ...] = ("red", "green", "blue")  # the extras that LAS and E57 store as colours

Extras = dict[str, NDArray[Any]]
"""Per-point fields besides those of `Cloud`, by name; each array has one value per point."""
Progress = Callable[[int], None]
"""Called with the number of points just written."""


@dataclass(frozen=True)
class StreamOptions:
    """What `CloudWriter` fixes before the first chunk.

    ``target`` is the final path (named in error messages; the chunks go to a temporary file);
    ``intensity_scale`` and ``slice_extra`` only concern LAS/LAZ (see `CloudWriter`).
    """

    target: Path
    fields: tuple[str, ...]
    intensity_scale: float | None
    slice_extra: bool


class ChunkWriter(Protocol):
    """One file being written chunk by chunk: the per-format half of `CloudWriter`."""

    def write(self, cloud: Cloud) -> None:
        """Append a non-empty, checked chunk."""

    def finish(self) -> None:
        """Complete the file after the last chunk."""

    def close(self) -> None:
        """Release what is open without completing the file (after a failure)."""


class CloudFormat(Protocol):
    """One file format; `lasermap_cli.io.clouds.registry` maps extensions onto instances."""

    def read(self, path: Path) -> tuple[Cloud, Extras]:
        """The cloud in ``path`` and its other per-point fields (missing attributes are zero)."""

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
        """Write a checked, non-empty ``cloud`` to ``path`` (a temporary file), in chunks."""

    def chunk_writer(self, path: Path, options: StreamOptions) -> ChunkWriter:
        """A writer of ``path`` (a temporary file) fed by `CloudWriter`; opens nothing yet."""


class GatheredChunks:
    """For a format that cannot append: keep the chunks and write them whole on `finish`."""

    def __init__(self, fmt: CloudFormat, path: Path, options: StreamOptions) -> None:
        self._format = fmt
        self._path = path
        self._options = options
        self._parts: list[Cloud] = []

    def write(self, cloud: Cloud) -> None:
        self._parts.append(cloud)

    def finish(self) -> None:
        cloud = Cloud.concatenate(self._parts)
        self._parts = []
        try:
            self._format.write(
                self._path,
                cloud,
                fields=self._options.fields,
                extras={},
                chunk_points=WRITE_CHUNK_POINTS,
                progress=None,
            )
        except (ExportError, OSError):
            raise
        except Exception as err:  # library errors (libE57) become one line
            raise ExportError(f"cannot write {self._options.target}: {one_line(err)}") from err

    def close(self) -> None:
        self._parts = []


def check_cloud(cloud: Cloud) -> None:
    """Raise `ExportError` for an empty cloud or one with non-finite coordinates or times."""
    if len(cloud) == 0:
        raise ExportError("the cloud is empty: nothing to export")
    finite = np.isfinite(cloud.xyz)
    if not finite.all():  # the flat test first: all(axis=1) over (N, 3) is ~5x slower
        bad = ~finite.all(axis=1)
        raise ExportError(
            f"the cloud has {int(bad.sum())} point(s) with NaN or infinite coordinates "
            f"(first at index {int(np.flatnonzero(bad)[0])})"
        )
    if not np.isfinite(cloud.time).all():
        raise ExportError("the cloud has NaN or infinite point times")


def check_fields(fields: Sequence[str]) -> tuple[str, ...]:
    """``fields`` normalised (stripped, lower case, once each); `ExportError` for unknown ones."""
    out = tuple(dict.fromkeys(f.strip().lower() for f in fields if f.strip()))
    if unknown := [f for f in out if f not in CLOUD_FIELDS]:
        raise ExportError(
            f"unknown cloud field(s) {', '.join(unknown)} (known: {', '.join(CLOUD_FIELDS)})"
        )
    return out


def check_extras(extras: Mapping[str, NDArray[Any]] | None, n: int) -> Extras:
    """The extras a file can carry for ``n`` points: numeric, named like identifiers, booleans
    as uint8; those named like xyz or a cloud field are dropped (the cloud's own win)."""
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


def has_rgb(extras: Extras) -> bool:
    """Whether ``extras`` carries all three colour channels (`RGB`)."""
    return all(c in extras for c in RGB)


def one_line(err: BaseException) -> str:
    """``Type: first line of the message``, for a library error inside one of ours."""
    text = str(err).strip().splitlines()
    return f"{err.__class__.__name__}: {text[0] if text else ''}".rstrip(": ")


@contextlib.contextmanager
def write_errors(path: Path) -> Iterator[None]:
    """Turn OS and library errors inside the block into one `ExportError` naming ``path``."""
    try:
        yield
    except ExportError:
        raise
    except OSError as err:
        raise output_error(path, err) from err
    except Exception as err:  # library errors (laspy, lazrs, libE57) become one line
        # the compressors report a full disk as their own error ("Failed to call seek")
        free = _free_bytes(path)
        if free is not None and free < NEARLY_FULL:
            raise ExportError(
                f"no space left on the device writing {path} ({free / 2**20:.0f} MiB free; "
                f"the writer said: {one_line(err)})"
            ) from err
        raise ExportError(f"cannot write {path}: {one_line(err)}") from err


#: free space below which a library's write error is taken for a full disk
NEARLY_FULL = 64 * 2**20


def _free_bytes(path: Path) -> int | None:
    folder = next((p for p in (path, *path.parents) if p.exists()), None)
    try:
        return None if folder is None else shutil.disk_usage(folder).free
    except OSError:
        return None


def chunks(n: int, size: int) -> Iterator[slice]:
    """Consecutive slices of at most ``size`` (at least 1) covering ``range(n)``."""
    size = max(int(size), 1)
    for start in range(0, n, size):
        yield slice(start, min(start + size, n))


def make_cloud(
    n: int,
    xyz: NDArray[Any],
    time: NDArray[Any] | None = None,
    intensity: NDArray[Any] | None = None,
    slice_index: NDArray[Any] | None = None,
    beam: NDArray[Any] | None = None,
) -> Cloud:
    """A `Cloud` of ``n`` points from columns of any numeric type; missing ones are zero."""
    return Cloud(
        np.ascontiguousarray(xyz, np.float64).reshape(n, 3),
        np.zeros(n) if time is None else np.asarray(time, np.float64),
        np.zeros(n, np.float32) if intensity is None else np.asarray(intensity, np.float32),
        np.zeros(n, np.int64) if slice_index is None else np.asarray(slice_index, np.int64),
        np.zeros(n, np.int32) if beam is None else np.asarray(beam, np.int32),
    )
