"""Many surveys, N at a time: local worker processes or a Dask distributed cluster.

Each survey runs into ``ROOT/<name>/`` through a work function (by default
`lasermap_cli.pipeline.run_survey`); a survey that fails is recorded with its one-line error and
does not stop the others. ``ROOT/summary.json`` is rewritten atomically after every survey, so a
long batch can be watched (surveys still running are ``pending``) and its final state is exact.

The work function must be importable by the workers (a module-level function): local workers are
spawned processes; Dask workers need lasermap installed and the logs and ROOT on a file system
they share with this machine.
"""

from __future__ import annotations

import csv
import json
import logging
import os
import re
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any, Literal

from lasermap_cli.errors import ConfigError, InputError, Interrupted, LasermapError
from lasermap_cli.io.atomic import atomic_write_text

__all__ = [
    "SUMMARY_NAME",
    "Survey",
    "SurveyResult",
    "WorkFunction",
    "read_manifest",
    "run_batch",
    "run_one",
    "surveys_from_paths",
]

logger = logging.getLogger(__name__)

SUMMARY_NAME = "summary.json"
LOG_NAME = "batch.log"
DASK_CONNECT_TIMEOUT_S = 30.0  # how long to wait for a --scheduler before giving up
Executor = Literal["local", "dask"]
WorkFunction = Callable[..., dict[str, Any]]


@dataclass(frozen=True)
class Survey:
    """One unit of a batch: a log, the folder name of its outputs, optional per-survey files."""

    log: Path
    name: str
    rig: Path | None = None
    pipeline: Path | None = None


@dataclass(frozen=True)
class SurveyResult:
    """What happened to one survey: ``status`` is ok or failed (pending while a batch runs)."""

    name: str
    log: str
    out_dir: str
    status: str
    error: str | None = None
    wall_s: float = 0.0
    outputs: list[str] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "log": self.log,
            "out_dir": self.out_dir,
            "status": self.status,
            "error": self.error,
            "wall_s": round(self.wall_s, 3),
            "outputs": self.outputs,
            "summary": self.summary,
        }


# --------------------------------------------------------------------------------------------
# naming surveys


_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


def _safe_name(text: str) -> str:
    name = _UNSAFE.sub("_", text).strip("._")
    return name or "survey"


def _log_stem(log: Path) -> str:
    name = log.name
    for suffix in (".bag", ".mcap", ".db3"):
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return log.stem if log.is_file() else name


def _unique(surveys: list[Survey]) -> list[Survey]:
    """Surveys with distinct folder names: duplicates get their parent folder, then a counter."""
    counts: dict[str, int] = {}
    for s in surveys:
        counts[s.name] = counts.get(s.name, 0) + 1
    renamed = [
        replace(s, name=_safe_name(f"{s.log.parent.name}_{s.name}")) if counts[s.name] > 1 else s
        for s in surveys
    ]
    seen: dict[str, int] = {}
    out: list[Survey] = []
    for s in renamed:
        n = seen.get(s.name, 0) + 1
        seen[s.name] = n
        out.append(s if n == 1 else replace(s, name=f"{s.name}-{n}"))
    return out


def surveys_from_paths(
    logs: Iterable[str | os.PathLike[str]],
    *,
    rig: Path | None = None,
    pipeline: Path | None = None,
) -> list[Survey]:
    """Surveys named after their log files (``site/a.bag`` → ``a``; clashes add the folder)."""
    surveys = [
        Survey(Path(log), _safe_name(_log_stem(Path(log))), rig=rig, pipeline=pipeline)
        for log in logs
    ]
    return _unique(surveys)


def read_manifest(path: str | os.PathLike[str]) -> list[Survey]:
    """Surveys listed in a YAML or CSV manifest; relative paths are relative to the manifest.

    YAML: a list (or ``surveys:`` holding a list) of entries ``{log, name?, rig?, pipeline?}`` or
    bare log paths. CSV: a header row with a ``log`` column and optional ``name``, ``rig``,
    ``pipeline`` columns.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"manifest not found: {path}")
    suffix = path.suffix.lower()
    entries: list[Any]
    if suffix in {".yaml", ".yml"}:
        import yaml

        try:
            data = yaml.safe_load(path.read_text())
        except yaml.YAMLError as err:
            raise ConfigError(f"{path}: not valid YAML ({err.__class__.__name__})") from err
        if isinstance(data, dict):
            data = data.get("surveys")
        if not isinstance(data, list):
            raise ConfigError(f"{path}: a manifest is a list of surveys (or 'surveys:' with one)")
        entries = data
    elif suffix == ".csv":
        with path.open(newline="") as handle:
            reader = csv.DictReader(handle)
            if reader.fieldnames is None or "log" not in reader.fieldnames:
                raise ConfigError(f"{path}: a CSV manifest needs a header row with a 'log' column")
            entries = [{k: v for k, v in row.items() if v not in (None, "")} for row in reader]
    else:
        raise ConfigError(f"{path}: unknown manifest format '{path.suffix}' (use .yaml or .csv)")

    base = path.parent
    surveys: list[Survey] = []
    for i, entry in enumerate(entries, start=1):
        if isinstance(entry, str):
            entry = {"log": entry}
        if not isinstance(entry, dict) or not entry.get("log"):
            raise ConfigError(f"{path}: survey {i} needs a 'log'")
        unknown = set(entry) - {"log", "name", "rig", "pipeline"}
        if unknown:
            raise ConfigError(
                f"{path}: survey {i}: unknown key '{sorted(unknown)[0]}' (known: log, name, rig, pipeline)"
            )

        def resolve(value: Any) -> Path | None:
            if value is None:
                return None
            p = Path(str(value)).expanduser()
            return p if p.is_absolute() else base / p

        log = resolve(entry["log"])
        assert log is not None
        name = _safe_name(str(entry["name"])) if entry.get("name") else _safe_name(_log_stem(log))
        surveys.append(
            Survey(
                log, name, rig=resolve(entry.get("rig")), pipeline=resolve(entry.get("pipeline"))
            )
        )
    if not surveys:
        raise ConfigError(f"{path}: the manifest lists no surveys")
    names = [s.name for s in surveys]
    if dupes := sorted({n for n in names if names.count(n) > 1}):
        raise ConfigError(f"{path}: survey name '{dupes[0]}' is used twice")
    return surveys


# --------------------------------------------------------------------------------------------
# one survey (runs in a worker)


def _one_line(text: str) -> str:
    line = " ".join(str(text).split())
    return line if len(line) <= 500 else line[:497] + "..."


class _ThreadFilter(logging.Filter):
    def __init__(self, ident: int) -> None:
        super().__init__()
        self.ident = ident

    def filter(self, record: logging.LogRecord) -> bool:
        return record.thread == self.ident


def _outputs(out_dir: Path) -> list[str]:
    if not out_dir.is_dir():
        return []
    return sorted(
        str(p.relative_to(out_dir))
        for p in out_dir.rglob("*")
        if p.is_file() and not p.name.startswith(".") and p.name != LOG_NAME
    )


def run_one(work: WorkFunction, survey: Survey, out_dir: Path, force: bool) -> dict[str, Any]:
    """Run ``work`` on one survey and never raise: the result dict says ok or failed.

    The survey's log records (this thread's only) also go to ``out_dir/batch.log``.
    """
    start = time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    handler = logging.FileHandler(out_dir / LOG_NAME, mode="w")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    handler.addFilter(_ThreadFilter(threading.get_ident()))
    root = logging.getLogger()
    root.addHandler(handler)
    level = root.level
    if level > logging.INFO or level == logging.NOTSET:
        root.setLevel(logging.INFO)
    status, error, summary = "ok", None, {}
    try:
        if not survey.log.exists():
            raise InputError(f"log not found: {survey.log}")
        summary = work(survey.log, out_dir, pipeline=survey.pipeline, rig=survey.rig, force=force)
        if not isinstance(summary, dict):
            summary = {"result": repr(summary)}
    except Interrupted:
        raise  # Ctrl-C stops the batch, not only this survey
    except LasermapError as err:
        status, error = "failed", _one_line(str(err))
        logging.getLogger(__name__).error("%s: %s", survey.name, error)
    except Exception as err:  # anything else is still one survey's failure, not the batch's
        status, error = "failed", _one_line(f"internal error: {err.__class__.__name__}: {err}")
        logging.getLogger(__name__).exception("%s failed", survey.name)
    finally:
        root.removeHandler(handler)
        root.setLevel(level)
        handler.close()
    return SurveyResult(
        name=survey.name,
        log=str(survey.log),
        out_dir=str(out_dir),
        status=status,
        error=error,
        wall_s=time.perf_counter() - start,
        outputs=_outputs(out_dir),
        summary=json.loads(json.dumps(summary, default=str)),
    ).to_dict()


def _result(d: dict[str, Any]) -> SurveyResult:
    return SurveyResult(**d)


def _failed(survey: Survey, out_dir: Path, error: str) -> SurveyResult:
    return SurveyResult(
        name=survey.name,
        log=str(survey.log),
        out_dir=str(out_dir),
        status="failed",
        error=_one_line(error),
        outputs=_outputs(out_dir),
    )


# --------------------------------------------------------------------------------------------
# the batch


def _write_summary(
    root: Path, surveys: Sequence[Survey], results: dict[str, SurveyResult], info: dict[str, Any]
) -> Path:
    rows = []
    for s in surveys:
        r = results.get(s.name)
        rows.append(
            r.to_dict()
            if r is not None
            else SurveyResult(s.name, str(s.log), str(root / s.name), "pending").to_dict()
        )
    done = [r for r in results.values()]
    document = {
        **info,
        "surveys": len(surveys),
        "ok": sum(r.ok for r in done),
        "failed": sum(not r.ok for r in done),
        "pending": len(surveys) - len(done),
        "results": rows,
    }
    return atomic_write_text(
        root / SUMMARY_NAME, json.dumps(document, indent=2, default=str) + "\n"
    )


def _run_local(
    work: WorkFunction,
    surveys: Sequence[Survey],
    root: Path,
    jobs: int,
    force: bool,
    done: Callable[[SurveyResult], None],
) -> None:
    """A process pool of ``jobs`` workers; surveys whose worker died are retried alone once."""
    import multiprocessing

    context = multiprocessing.get_context("spawn")  # no forked copies of open files/threads
    broken: list[Survey] = []
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures: dict[Future[dict[str, Any]], Survey] = {
            pool.submit(run_one, work, s, root / s.name, force): s for s in surveys
        }
        try:
            for future in as_completed(futures):
                survey = futures[future]
                try:
                    done(_result(future.result()))
                except BrokenProcessPool:
                    broken.append(survey)
                except Exception as err:  # e.g. the work function cannot be pickled
                    done(_failed(survey, root / survey.name, f"{err.__class__.__name__}: {err}"))
        except BaseException:  # Ctrl-C: start nothing new; running surveys stop on their own
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    for survey in broken:  # which survey killed the pool is unknown: rerun each in isolation
        logger.warning("%s: a worker process died; retrying it alone", survey.name)
        with ProcessPoolExecutor(max_workers=1, mp_context=context) as pool:
            try:
                done(
                    _result(pool.submit(run_one, work, survey, root / survey.name, force).result())
                )
            except BrokenProcessPool:
                done(
                    _failed(
                        survey,
                        root / survey.name,
                        "the worker process died (killed, e.g. out of memory, or crashed)",
                    )
                )


def _run_dask(
    work: WorkFunction,
    surveys: Sequence[Survey],
    root: Path,
    jobs: int,
    force: bool,
    done: Callable[[SurveyResult], None],
    scheduler: str | None,
) -> None:
    """Submit every survey to a Dask cluster (``scheduler`` address, or a local one of ``jobs``)."""
    try:
        from distributed import Client, LocalCluster
        from distributed import as_completed as dask_as_completed
    except ImportError as err:
        raise ConfigError(
            "--executor dask needs Dask distributed: pip install 'lasermap[dask]'"
        ) from err
    cluster = None
    try:
        if scheduler:
            client = Client(scheduler, timeout=f"{DASK_CONNECT_TIMEOUT_S}s")
        else:
            cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True)
            client = Client(cluster)
    except (OSError, TimeoutError) as err:
        raise ConfigError(
            f"cannot reach the Dask scheduler {scheduler}: {err.__class__.__name__}: {err}"
        ) from err
    try:
        futures = {
            client.submit(
                run_one,
                work,
                s,
                root / s.name,
                force,
                key=f"lasermap-{s.name}-{time.time_ns()}",
                pure=False,
            ): s
            for s in surveys
        }
        for future in dask_as_completed(list(futures)):
            survey = futures[future]
            try:
                done(_result(future.result()))
            except Exception as err:  # KilledWorker, CancelledError, unpicklable work …
                done(_failed(survey, root / survey.name, f"{err.__class__.__name__}: {err}"))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_batch(
    surveys: Sequence[Survey] | Sequence[str | os.PathLike[str]],
    root: str | os.PathLike[str],
    *,
    jobs: int = 1,
    work: WorkFunction | None = None,
    executor: Executor = "local",
    scheduler: str | None = None,
    force: bool = False,
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
    on_result: Callable[[SurveyResult], None] | None = None,
) -> list[SurveyResult]:
    """Run every survey into ``root/<name>/``, ``jobs`` at a time; results in input order.

    ``work(log, out_dir, *, pipeline, rig, force) -> dict`` defaults to
    `lasermap_cli.pipeline.run_survey`; it must be a module-level (picklable) function (in a
    script, call `run_batch` under ``if __name__ == "__main__":``: workers are spawned). A
    `LasermapError` (or any exception) fails only that survey. ``executor`` ``"dask"`` submits to
    the cluster at ``scheduler`` (a ``tcp://host:port`` address; without one a local cluster of
    ``jobs`` worker processes is started). ``on_result`` is called as each survey finishes.
    ``root/summary.json`` is rewritten after every survey. ``overrides`` (parameters by section,
    as `lasermap run --set`) are passed to ``work`` as its ``overrides`` keyword.
    """
    if work is None:
        from lasermap_cli.pipeline import run_survey

        work = run_survey
    plan = _unique([s if isinstance(s, Survey) else surveys_from_paths([s])[0] for s in surveys])
    if not plan:
        raise InputError("no surveys to run")
    names = [s.name for s in plan]
    if dupes := sorted({n for n in names if names.count(n) > 1}):
        raise InputError(f"two surveys would write to the same folder '{dupes[0]}'")
    if jobs < 1:
        raise ConfigError(f"--jobs must be at least 1, got {jobs}")
    if executor not in ("local", "dask"):
        raise ConfigError(f"unknown executor '{executor}' (known: local, dask)")
    out_root = Path(root)
    try:
        out_root.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(f"cannot create {out_root}: {err.strerror or err}") from err

    info: dict[str, Any] = {
        "root": str(out_root),
        "executor": executor,
        "scheduler": scheduler,
        "jobs": jobs,
        "work": f"{getattr(work, '__module__', '?')}.{getattr(work, '__qualname__', repr(work))}",
    }
    if overrides:
        info["overrides"] = {k: dict(v) for k, v in overrides.items()}
        work = partial(work, overrides=overrides)  # picklable: a module-level function's partial
    results: dict[str, SurveyResult] = {}
    lock = threading.Lock()
    start = time.perf_counter()

    def done(result: SurveyResult) -> None:
        with lock:
            results[result.name] = result
            _write_summary(
                out_root, plan, results, {**info, "wall_s": round(time.perf_counter() - start, 3)}
            )
        logger.info(
            "%s: %s in %.1f s%s",
            result.name,
            result.status,
            result.wall_s,
            f" ({result.error})" if result.error else "",
        )
        if on_result is not None:
            on_result(result)

    _write_summary(out_root, plan, results, {**info, "wall_s": 0.0})
    if executor == "dask":
        _run_dask(work, plan, out_root, jobs, force, done, scheduler)
    else:
        _run_local(work, plan, out_root, jobs, force, done)
    _write_summary(
        out_root, plan, results, {**info, "wall_s": round(time.perf_counter() - start, 3)}
    )
    return [results[s.name] for s in plan]
