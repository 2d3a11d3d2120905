"""``report.json``: one section per stage, merged atomically; resource figures for each."""

from __future__ import annotations

import json
import os
import platform
import resource
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from lasermap_cli.io.atomic import atomic_write_text

__all__ = ["StageClock", "peak_rss_mb", "read_report", "stage_clock", "update_report"]

REPORT_NAME = "report.json"


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far, in MiB."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0


def read_report(out_dir: str | os.PathLike[str]) -> dict[str, Any]:
    path = Path(out_dir) / REPORT_NAME
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError:
        return {}
    return data if isinstance(data, dict) else {}


def _jsonable(value: Any) -> Any:
    import numpy as np

    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return value


def update_report(out_dir: str | os.PathLike[str], section: str, content: dict[str, Any]) -> Path:
    """Replace ``section`` of ``out_dir/report.json`` with ``content`` (other sections kept)."""
    report = read_report(out_dir)
    report.setdefault(
        "lasermap",
        {"version": _version(), "machine": platform.machine(), "python": platform.python_version()},
    )
    report[section] = _jsonable(content)
    return atomic_write_text(
        Path(out_dir) / REPORT_NAME,
        json.dumps(report, indent=2, allow_nan=False, default=str) + "\n",
    )


def _version() -> str:
    from lasermap_cli import __version__

    return __version__


class StageClock:
    """Wall time, CPU time and peak RSS of a stage; `figures()` gives them as a dict."""

    def __init__(self) -> None:
        self._wall0 = time.perf_counter()
        self._cpu0 = time.process_time()
        self.wall_s = 0.0
        self.cpu_s = 0.0

    def stop(self) -> None:
        self.wall_s = time.perf_counter() - self._wall0
        self.cpu_s = time.process_time() - self._cpu0

    def figures(self) -> dict[str, float]:
        return {
            "wall_s": round(self.wall_s, 3),
            "cpu_s": round(self.cpu_s, 3),
            "peak_rss_mb": round(peak_rss_mb(), 1),
        }


@contextmanager
def stage_clock() -> Iterator[StageClock]:
    """Time a block: ``with stage_clock() as clock: ...; clock.figures()``."""
    clock = StageClock()
    try:
        yield clock
    finally:
        clock.stop()
