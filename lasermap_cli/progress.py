"""Progress display for the CLI layer: a rich bar on a terminal, plain log lines otherwise.

Core functions never draw; they accept a ``progress: Callable[[int], None]`` callback
(units done since the last call) that the CLI builds here.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

__all__ = ["ProgressCallback", "interactive", "progress_bar"]

ProgressCallback = Callable[[int], None]
logger = logging.getLogger(__name__)


def interactive() -> bool:
    """True when stderr is a terminal and we are not under CI."""
    return sys.stderr.isatty() and os.environ.get("CI", "").lower() not in {"1", "true", "yes"}


@contextmanager
def progress_bar(
    description: str, total: int | None, unit: str = "items"
) -> Iterator[ProgressCallback]:
    """Yield a callback advancing a bar of ``total`` ``unit``; shows the rate (e.g. scans/s)."""
    if interactive():
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        columns = (
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("[cyan]{task.fields[rate]}"),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
        )
        start = time.perf_counter()
        with Progress(*columns, transient=False) as progress:
            task = progress.add_task(description, total=total, rate="")
            done = 0

            def advance(n: int = 1) -> None:
                nonlocal done
                done += n
                elapsed = max(time.perf_counter() - start, 1e-9)
                progress.update(task, advance=n, rate=f"{done / elapsed:,.0f} {unit}/s")

            yield advance
        return

    start = time.perf_counter()
    state = {"done": 0, "last": start}

    def log_line(n: int = 1) -> None:
        state["done"] += n
        now = time.perf_counter()
        if now - state["last"] >= 10.0:
            state["last"] = now
            of = f"/{total}" if total else ""
            logger.info(
                "%s: %d%s %s (%.0f %s/s)",
                description,
                state["done"],
                of,
                unit,
                state["done"] / (now - start),
                unit,
            )

    yield log_line
    elapsed = max(time.perf_counter() - start, 1e-9)
    logger.info(
        "%s: %d %s in %.1f s (%.0f %s/s)",
        description,
        state["done"],
        unit,
        elapsed,
        state["done"] / elapsed,
        unit,
    )
