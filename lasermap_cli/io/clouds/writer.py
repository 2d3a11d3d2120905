"""`CloudWriter`: a cloud written chunk by chunk (added for the unwind stage: clouds larger
than memory), through the format's `ChunkWriter` from the registry."""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType

from lasermap_cli.cloud import Cloud
from lasermap_cli.errors import ExportError
from lasermap_cli.io.atomic import atomic_path
from lasermap_cli.io.clouds.base import (
    DEFAULT_FIELDS,
    ChunkWriter,
    StreamOptions,
    check_cloud,
    check_fields,
    write_errors,
)
from lasermap_cli.io.clouds.registry import FORMATS, cloud_format

__all__ = ["CloudWriter"]

logger = logging.getLogger(__name__)


class CloudWriter:
    """Write a cloud chunk by chunk, atomically: ``with CloudWriter(path) as w: w.write(c)``.

    LAS/LAZ and PLY stream (memory bounded by one chunk); PCD and E57 gather the chunks and
    write them whole on close. The file appears under ``path`` only when the block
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
        self.fields = check_fields(fields)
        self.intensity_scale = intensity_scale  # as given; LAS picks its own when None
        self.slice_extra = True if slice_extra is None else bool(slice_extra)
        self.points = 0
        self._stack: contextlib.ExitStack | None = None
        self._chunks: ChunkWriter | None = None

    def __enter__(self) -> CloudWriter:
        self._stack = contextlib.ExitStack()
        try:
            tmp = self._stack.enter_context(atomic_path(self.path))
        except BaseException:
            self._stack.close()
            raise
        options = StreamOptions(self.path, self.fields, self.intensity_scale, self.slice_extra)
        self._chunks = FORMATS[self.format].chunk_writer(tmp, options)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        assert self._stack is not None
        try:
            if exc_type is None:
                self._finish()
        except BaseException as err:
            self._release()
            self._stack.__exit__(type(err), err, err.__traceback__)  # removes the temporary
            raise
        self._release()
        self._stack.__exit__(exc_type, exc, tb)

    def write(self, cloud: Cloud) -> None:
        """Append ``cloud``'s points (an empty cloud is ignored)."""
        if self._chunks is None:
            raise ExportError("CloudWriter.write outside its 'with' block")
        if len(cloud) == 0:
            return
        check_cloud(cloud)
        with write_errors(self.path):
            self._chunks.write(cloud)
        self.points += len(cloud)

    def _finish(self) -> None:
        if self.points == 0:
            raise ExportError("the cloud is empty: nothing to export")
        assert self._chunks is not None
        with write_errors(self.path):
            self._chunks.finish()

    def _release(self) -> None:
        """Close what the format still holds open; the writer is done with after this."""
        chunks, self._chunks = self._chunks, None
        if chunks is None:
            return
        try:
            chunks.close()
        except Exception:  # already failing: the temporary file is removed anyway
            logger.debug("closing %s failed", self.path, exc_info=True)
