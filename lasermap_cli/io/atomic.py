"""Atomic output: write to a temporary file beside the target, rename on success.

A failed or interrupted write never leaves a half file under the final name, and an
existing file is only replaced once the new one is complete. A stage's outputs go through
`staged_outputs`: written into a staging folder, moved into place together when the stage
succeeds. `check_output_dir` / `check_output_file` find an unusable output before any work
starts, and a full disk, a read-only file system or an I/O error becomes one `ExportError`
that says so (`output_error`).
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from lasermap_cli.errors import ExportError

__all__ = [
    "WRITE_ERRNOS",
    "atomic_dir",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_free_space",
    "check_output_dir",
    "check_output_file",
    "output_error",
    "remove_stale_temporaries",
    "staged_outputs",
]

#: errors of the file system being written, not of the data: reported as output errors
WRITE_ERRNOS = frozenset(
    {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EIO, errno.EFBIG, errno.EACCES, errno.EPERM}
)


def output_error(path: str | os.PathLike[str], err: OSError) -> ExportError:
    """The one line for a write that failed: a full disk names itself and the space left."""
    path = Path(path)
    if err.errno in (errno.ENOSPC, errno.EDQUOT):
        folder = next((p for p in (path, *path.parents) if p.exists()), Path("."))
        try:
            free = f" ({shutil.disk_usage(folder).free / 2**20:.0f} MiB free)"
        except OSError:
            free = ""
        return ExportError(f"no space left on the device writing {path}{free}")
    if err.errno == errno.EROFS:
        return ExportError(f"cannot write {path}: the file system is read-only")
    return ExportError(f"cannot write {path}: {err.strerror or err}")


def check_output_dir(folder: str | os.PathLike[str]) -> Path:
    """Make ``folder`` (and its parents) and prove a file can be created in it, before any work.

    Fails with one `ExportError` when it names a file, lies under a folder that cannot be
    written, or on a read-only or full file system."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ExportError(f"output folder {folder} is a file")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=".lasermap-check.", dir=folder)
        try:
            os.write(fd, b"lasermap")  # a full disk fails here, not at mkstemp
        finally:
            os.close(fd)
            os.unlink(name)
    except FileExistsError as err:
        raise ExportError(f"output folder {folder}: a parent is a file") from err
    except NotADirectoryError as err:
        raise ExportError(f"output folder {folder}: a parent is a file") from err
    except OSError as err:
        raise output_error(folder, err) from err
    return folder


def check_free_space(folder: str | os.PathLike[str], need: int, what: str) -> None:
    """Refuse to start when ``folder``'s file system has less than ``need`` bytes free."""
    try:
        free = shutil.disk_usage(folder).free
    except OSError:
        return  # unknown: the writes will say so if it runs out
    if free < need:
        raise ExportError(
            f"{folder}: {free / 2**20:.0f} MiB free on its device, and {what} needs about "
            f"{need / 2**20:.0f} MiB; free some space or write elsewhere (-o)"
        )


def check_output_file(path: str | os.PathLike[str]) -> Path:
    """`check_output_dir` for a file's folder, and that ``path`` is not a folder itself."""
    path = Path(path)
    if path.is_dir():
        raise ExportError(f"output {path} is a folder; name a file")
    check_output_dir(path.parent if str(path.parent) else Path("."))
    return path


def _file_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


_FILE_MODE = _file_mode()


@contextlib.contextmanager
def atomic_path(final: str | os.PathLike[str], *, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path in ``final``'s folder; rename it to ``final`` when the block succeeds.

    The temporary name keeps ``final``'s suffix (or ``suffix``) so that libraries that pick a
    format by extension still work. On any exception the temporary file is removed.
    """
    final = Path(final)
    folder = final.parent if str(final.parent) else Path(".")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(
            prefix=f".{final.stem}.tmp.",
            suffix=suffix if suffix is not None else final.suffix,
            dir=folder,
        )
    except OSError as err:
        raise ExportError(f"cannot write {final}: {err.strerror or err}") from err
    os.close(fd)
    tmp = Path(name)
    os.chmod(tmp, _FILE_MODE)
    try:
        yield tmp
        os.replace(tmp, final)
    except OSError as err:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if err.errno in WRITE_ERRNOS:
            raise output_error(final, err) from err
        raise
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def atomic_write_bytes(final: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``final`` atomically."""
    with atomic_path(final) as tmp:
        tmp.write_bytes(data)
    return Path(final)


def atomic_write_text(final: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``final`` atomically."""
    return atomic_write_bytes(final, text.encode("utf-8"))


@contextlib.contextmanager
def atomic_dir(final: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a fresh temporary folder beside ``final``; it replaces ``final`` when the block succeeds.

    Used for outputs that are folders (ROS 2 bags). An existing ``final`` is removed only after
    the new folder is complete.
    """
    import shutil

    final = Path(final)
    folder = final.parent if str(final.parent) else Path(".")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.tmp.", dir=folder))
    except OSError as err:
        raise ExportError(f"cannot write {final}: {err.strerror or err}") from err
    try:
        yield tmp
        if final.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{final.name}.old.", dir=folder))
            os.replace(final, old / final.name)
            os.replace(tmp, final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


@contextlib.contextmanager
def staged_outputs(folder: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a staging folder inside ``folder``; what is written there moves into ``folder``
    when the block succeeds (the files keep their names, so a map's YAML still finds its
    image), and nothing does when it fails. A stage's outputs appear together or not at all."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=".staging.", dir=folder))
    except OSError as err:
        raise output_error(folder, err) from err
    try:
        yield stage
        for path in sorted(stage.iterdir()):
            os.replace(path, folder / path.name)
    except OSError as err:
        if err.errno not in WRITE_ERRNOS:
            raise
        name = Path(err.filename).name if err.filename else ""
        raise output_error(folder / name if name else folder, err) from err
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def remove_stale_temporaries(folder: str | os.PathLike[str]) -> list[str]:
    """Remove what a killed run left in ``folder`` (staging folders, temporary files of this
    module's naming); returns their names. Call it only where no other run writes."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    removed = []
    for path in folder.iterdir():
        name = path.name
        if path.is_dir() and name.startswith(".staging."):
            shutil.rmtree(path, ignore_errors=True)
        elif path.is_file() and name.startswith(".") and ".tmp." in name:
            with contextlib.suppress(OSError):
                path.unlink()
        else:
            continue
        removed.append(name)
    return removed
