"""The stage graph behind ``lasermap run``: declarative pipelines, resumable stages, one report.

A pipeline file (``pipelines/*.yaml``) names its stages in order and the parameters that
override each stage's defaults, and optionally the 3D sensor's gates shared by every stage::

    description: profiler + self-rotating scanner
    gating: {max_range: 60.0}
    stages:
      slam2d: {odometry_topic: /odom}
      unwind: {}

A stage is a function ``run(ctx: StageContext) -> section`` in ``lasermap_cli/stages/``; this
module times it, prefixes its errors with its name and writes its section of report.json — for
`lasermap run` and the single-stage commands alike (`execute`).

A stage is skipped when its recorded fingerprint (stage name, effective parameters, gates,
topics, rig and the content of its inputs) matches and its outputs are still the files it wrote;
``force`` reruns. Every output is written atomically by the stage, and the fingerprint is
recorded only after the stage completes, so an interrupted run resumes from the first incomplete
stage.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import logging
import os
from collections.abc import Callable, Mapping
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import yaml

from lasermap_cli.config.base import StageConfig, load_yaml_with_lines, validate
from lasermap_cli.config.gating import GatingConfig
from lasermap_cli.errors import ConfigError, Interrupted, LasermapError, StageError
from lasermap_cli.io.atomic import (
    atomic_write_text,
    check_free_space,
    check_output_dir,
    remove_stale_temporaries,
)
from lasermap_cli.io.rig import read_rig
from lasermap_cli.io.sensors import SensorOptions, check_topics
from lasermap_cli.progress import ProgressCallback, progress_bar
from lasermap_cli.report import read_report, stage_clock, update_report
from lasermap_cli.resources import pipelines_dir

__all__ = [
    "DEFAULT_PIPELINE",
    "STAGES",
    "Overrides",
    "Pipeline",
    "ProgressFactory",
    "Section",
    "StageContext",
    "StageSpec",
    "execute",
    "load_pipeline",
    "parse_overrides",
    "run_pipeline",
    "run_survey",
]

logger = logging.getLogger(__name__)

DEFAULT_PIPELINE = "backpack"
#: a full run's outputs against its log's size (the sample's lz4 bag: 0.64); a run refuses to
#: start with less free space than this share of the log
OUTPUT_SHARE = 0.7
#: the pipeline-level section of the 3D sensor's gates (beside the stages' sections)
GATING = "gating"

ProgressFactory = Callable[[str, "int | None", str], AbstractContextManager[ProgressCallback]]
#: a stage's section of report.json (JSON values)
Section = dict[str, Any]
#: parameter overrides by section: {"slam2d": {"odometry_topic": "/odom"}, "gating": {...}}
Overrides = Mapping[str, Mapping[str, Any]]


@dataclass(frozen=True)
class StageContext:
    """What a stage gets: the log, where to write, its parameters, the 3D sensor's gates, the
    user's sensor choices (rig file, topics) and how to show progress."""

    log: Path
    out_dir: Path
    config: StageConfig
    sensors: SensorOptions = field(default_factory=SensorOptions)
    gating: GatingConfig = field(default_factory=GatingConfig)
    progress: ProgressFactory = progress_bar

    def path(self, name: str) -> Path:
        return self.out_dir / name


StageFunction = Callable[[StageContext], Section]


@dataclass(frozen=True)
class StageSpec:
    """A stage: its implementation (``module:function``), parameter model, inputs and outputs in OUT."""

    name: str
    function: str
    config: str
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    optional_inputs: tuple[str, ...] = ()
    reads_sensor: bool = False  # the 3D sensor's gates are part of its fingerprint

    def required_inputs(self, config: StageConfig) -> tuple[str, ...]:
        """Files in OUT the stage needs with ``config`` (e.g. the unwind of a calibrated rig
        also needs rig.yaml: `StageConfig.extra_inputs`)."""
        return (*self.inputs, *config.extra_inputs())

    def produced_outputs(self, config: StageConfig) -> tuple[str, ...]:
        """Files in OUT the stage writes with ``config`` (the export's 3D grid, floor/ceiling
        grids or trajectory when asked for: `StageConfig.extra_outputs`); a resumed run reruns
        the stage when one of them is missing or changed."""
        return (*self.outputs, *config.extra_outputs())

    def load_function(self) -> StageFunction:
        module, _, attr = self.function.partition(":")
        fn: StageFunction = getattr(importlib.import_module(module), attr)
        return fn

    def load_config_model(self) -> type[StageConfig]:
        module, _, attr = self.config.partition(":")
        model: type[StageConfig] = getattr(importlib.import_module(module), attr)
        return model


STAGES: dict[str, StageSpec] = {
    spec.name: spec
    for spec in [
        StageSpec(
            "slam2d",
            "lasermap_cli.stages.slam2d:run",
            "lasermap_cli.config.slam2d:Slam2dConfig",
            outputs=("trajectory_2d.tum", "map_2d.pgm", "map_2d.yaml"),
        ),
        StageSpec(
            "unwind",
            "lasermap_cli.stages.unwind:run",
            "lasermap_cli.config.unwind:UnwindConfig",
            inputs=("trajectory_2d.tum",),
            outputs=("cloud_unwound.laz",),
            reads_sensor=True,
        ),
        StageSpec(
            "calibrate",
            "lasermap_cli.stages.calibrate:run",
            "lasermap_cli.config.calibrate:CalibrateConfig",
            inputs=("trajectory_2d.tum",),
            outputs=("rig.yaml",),
            reads_sensor=True,
        ),
        StageSpec(
            "refine",
            "lasermap_cli.stages.refine:run",
            "lasermap_cli.config.refine:RefineConfig",
            inputs=("trajectory_2d.tum",),
            optional_inputs=("rig.yaml",),
            outputs=("trajectory.tum", "cloud.laz"),
            reads_sensor=True,
        ),
        StageSpec(
            "export",
            "lasermap_cli.stages.export:run",
            "lasermap_cli.config.export:ExportConfig",
            optional_inputs=(
                "cloud.laz",
                "cloud_unwound.laz",
                "trajectory.tum",
                "trajectory_2d.tum",
            ),
            outputs=("occupancy.pgm", "occupancy.yaml"),
        ),
    ]
}


@dataclass(frozen=True)
class Pipeline:
    """An ordered list of stages with their validated parameters."""

    name: str
    source: str
    description: str
    stages: tuple[str, ...]
    configs: dict[str, StageConfig] = field(default_factory=dict)
    gating: GatingConfig = field(default_factory=GatingConfig)

    def effective_config(self) -> dict[str, Any]:
        return {
            "pipeline": self.name,
            "source": self.source,
            "description": self.description,
            GATING: self.gating.model_dump(mode="json"),
            "stages": {name: self.configs[name].model_dump(mode="json") for name in self.stages},
        }


def resolve_pipeline_path(pipeline: str | os.PathLike[str] | None) -> Path:
    """A pipeline file from a path or a name of the packaged pipelines (default: backpack)."""
    if pipeline is None:
        pipeline = DEFAULT_PIPELINE
    path = Path(pipeline)
    if path.is_file():
        return path
    folder = pipelines_dir()
    named = folder / f"{pipeline}.yaml"
    if named.is_file():
        return named
    known = ", ".join(sorted(p.stem for p in folder.glob("*.yaml"))) or "none"
    raise ConfigError(f"pipeline not found: {pipeline} (known pipelines: {known})")


def parse_overrides(assignments: list[str] | None) -> dict[str, dict[str, Any]]:
    """``["slam2d.odometry_topic=/odom", "gating.max_range=60"]`` → overrides by section; each
    value is read as YAML (``[x, y]``, ``60``, ``null``)."""
    out: dict[str, dict[str, Any]] = {}
    for text in assignments or []:
        key, sep, value = text.partition("=")
        section, dot, name = key.strip().partition(".")
        if not sep or not dot or not section or not name:
            raise ConfigError(
                f"--set {text!r}: expected SECTION.KEY=VALUE, e.g. gating.max_range=60"
            )
        try:
            parsed = yaml.safe_load(value) if value.strip() else None
        except (yaml.YAMLError, ValueError, RecursionError) as err:  # e.g. 2020-13-45, [[[…
            raise ConfigError(f"--set {text!r}: the value is not valid YAML") from err
        out.setdefault(section.strip(), {})[name.strip()] = parsed
    return out


def load_pipeline(
    pipeline: str | os.PathLike[str] | None = None, overrides: Overrides | None = None
) -> Pipeline:
    """Read and validate a pipeline file, then apply ``overrides`` (e.g. from ``--set``);
    unknown stages or parameters name their file and line."""
    path = resolve_pipeline_path(pipeline)
    data, lines = load_yaml_with_lines(path)
    unknown_keys = set(data) - {"description", GATING, "stages"}
    if unknown_keys:
        key = sorted(unknown_keys)[0]
        raise ConfigError(
            f"{path}:{lines.get((key,), 1)}: unknown key '{key}' "
            f"(expected: description, {GATING}, stages)"
        )
    stages = data.get("stages")
    if not isinstance(stages, dict) or not stages:
        raise ConfigError(
            f"{path}: 'stages' must be a non-empty mapping of stage name to parameters"
        )
    extra = dict(overrides or {})
    for section in extra:
        if section != GATING and section not in stages:
            known = ", ".join([GATING, *stages])
            raise ConfigError(f"--set: no section '{section}' in pipeline {path.stem} ({known})")
    configs: dict[str, StageConfig] = {}
    for name, given in stages.items():
        if name not in STAGES:
            known = ", ".join(STAGES)
            raise ConfigError(
                f"{path}:{lines.get(('stages', name), 1)}: unknown stage '{name}' (known: {known})"
            )
        if given is None:
            given = {}
        if not isinstance(given, dict):
            raise ConfigError(
                f"{path}:{lines.get(('stages', name), 1)}: parameters of '{name}' must be a mapping"
            )
        model = STAGES[name].load_config_model()
        configs[name] = validate(
            model,
            {**given, **extra.get(name, {})},
            source=str(path),
            lines=lines,
            prefix=("stages", name),
        )
    gating_data = data.get(GATING) or {}
    if not isinstance(gating_data, dict):
        raise ConfigError(f"{path}:{lines.get((GATING,), 1)}: '{GATING}' must be a mapping")
    gating = validate(
        GatingConfig,
        {**gating_data, **extra.get(GATING, {})},
        source=str(path),
        lines=lines,
        prefix=(GATING,),
    )
    return Pipeline(
        name=path.stem,
        source=str(path),
        description=str(data.get("description", "")),
        stages=tuple(stages),
        configs=configs,
        gating=gating,
    )


def _file_digest(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _log_bytes(log: Path) -> int:
    files = [p for p in log.rglob("*") if p.is_file()] if log.is_dir() else [log]
    return sum(p.stat().st_size for p in files)


def _log_identity(log: Path) -> dict[str, Any]:
    """Cheap identity of a (possibly huge) log: every file's name, size and modification time."""
    files = sorted(p for p in log.rglob("*") if p.is_file()) if log.is_dir() else [log]
    return {
        str(p.relative_to(log) if log.is_dir() else p.name): [
            p.stat().st_size,
            p.stat().st_mtime_ns,
        ]
        for p in files
    }


def fingerprint(spec: StageSpec, ctx: StageContext) -> str:
    """Hash of what a stage's result depends on: parameters, topics, rig, log identity, input contents."""
    inputs: dict[str, Any] = {}
    for name in (*spec.required_inputs(ctx.config), *spec.optional_inputs):
        path = ctx.path(name)
        inputs[name] = _file_digest(path) if path.is_file() else None
    rig = ctx.sensors.rig
    document = {
        "stage": spec.name,
        "config": ctx.config.model_dump(mode="json"),
        "profiler_topic": ctx.sensors.profiler_topic,
        "scanner_topic": ctx.sensors.scanner_topic,
        "rig": _file_digest(rig) if rig is not None and rig.is_file() else None,
        "log": _log_identity(ctx.log),
        "inputs": inputs,
    }
    if spec.reads_sensor:
        document[GATING] = ctx.gating.model_dump(mode="json")
    return hashlib.sha256(json.dumps(document, sort_keys=True).encode()).hexdigest()


def _outputs_intact(spec: StageSpec, ctx: StageContext, recorded: dict[str, Any]) -> bool:
    sizes = recorded.get("outputs", {})
    for name in spec.produced_outputs(ctx.config):
        path = ctx.path(name)
        if not path.is_file() or sizes.get(name) != path.stat().st_size:
            return False
    return True


def _select_stages(pipeline: Pipeline, start: str | None, until: str | None) -> list[str]:
    names = list(pipeline.stages)
    for bound in (start, until):
        if bound is not None and bound not in names:
            raise ConfigError(
                f"stage '{bound}' is not in pipeline {pipeline.name} (stages: {', '.join(names)})"
            )
    first = names.index(start) if start else 0
    last = names.index(until) if until else len(names) - 1
    if first > last:
        raise ConfigError(f"--from {start} comes after --until {until}")
    return names[first : last + 1]


def execute(
    name: str, report_dir: Path, work: Callable[[], Section], *, prefix: str = ""
) -> Section:
    """Run one stage's ``work``: time it, prefix its errors with ``prefix``, and write its
    section (with wall time, CPU time and peak memory) into ``report_dir/report.json``; returns
    the section. The one place that does this, for `lasermap run` and each stage's command."""
    with stage_clock() as clock:
        try:
            section = work()
        except LasermapError as err:
            if not prefix:
                raise
            raise type(err)(f"{prefix}{err}") from err
        except KeyboardInterrupt as err:
            raise Interrupted(
                f"interrupted during stage {name}; completed stages and outputs are kept, and "
                "the same command resumes"
            ) from err
    clock.stop()
    section = {**section, **clock.figures()}
    update_report(report_dir, name, section)
    return section


def run_pipeline(
    log: Path,
    out_dir: Path,
    pipeline: Pipeline,
    *,
    sensors: SensorOptions | None = None,
    force: bool = False,
    start: str | None = None,
    until: str | None = None,
    progress: ProgressFactory = progress_bar,
    on_stage: Callable[[str, str], None] | None = None,
) -> dict[str, Any]:
    """Run the pipeline's stages in order (resuming), returning a summary per stage.

    ``on_stage(name, status)`` is called with status "start", "skipped" or "done".
    """
    if not log.exists():
        raise StageError(f"log not found: {log}")
    sensors = sensors or SensorOptions()
    names = _select_stages(pipeline, start, until)
    # what can be checked before any work: the rig file, the topics named, the output folder
    if sensors.rig is not None:
        read_rig(sensors.rig)
    if sensors.profiler_topic is not None or sensors.scanner_topic is not None:
        check_topics(log, sensors)
    check_output_dir(out_dir)
    check_free_space(
        out_dir, int(OUTPUT_SHARE * _log_bytes(log)), "a run of this log (about 0.7× its size)"
    )
    if stale := remove_stale_temporaries(out_dir):
        logger.info("removed %d temporary file(s) an earlier, killed run left", len(stale))
    atomic_write_text(
        out_dir / "config.yaml",
        yaml.safe_dump(pipeline.effective_config(), sort_keys=False, allow_unicode=True),
    )
    summary: dict[str, Any] = {}
    for name in names:
        spec = STAGES[name]
        ctx = StageContext(
            log=log,
            out_dir=out_dir,
            config=pipeline.configs[name],
            sensors=sensors,
            gating=pipeline.gating,
            progress=progress,
        )
        missing = [n for n in spec.required_inputs(ctx.config) if not ctx.path(n).is_file()]
        if missing:
            raise StageError(
                f"stage {name} needs {', '.join(missing)} in {out_dir}: run the stages before it first"
            )
        key = fingerprint(spec, ctx)
        recorded = read_report(out_dir).get("pipeline", {}).get("stages", {}).get(name, {})
        if (
            not force
            and recorded.get("fingerprint") == key
            and _outputs_intact(spec, ctx, recorded)
        ):
            logger.info("stage %s: up to date, skipped", name)
            summary[name] = {
                "status": "skipped",
                **{k: recorded[k] for k in ("wall_s",) if k in recorded},
            }
            if on_stage:
                on_stage(name, "skipped")
            continue
        if on_stage:
            on_stage(name, "start")
        section = execute(
            name, out_dir, partial(spec.load_function(), ctx), prefix=f"stage {name}: "
        )
        figures = {k: section[k] for k in ("wall_s", "cpu_s", "peak_rss_mb")}
        _record_stage(out_dir, spec, ctx, key, figures)
        summary[name] = {"status": "done", **figures}
        if on_stage:
            on_stage(name, "done")
    return summary


def _record_stage(
    out_dir: Path, spec: StageSpec, ctx: StageContext, key: str, figures: dict[str, Any]
) -> None:
    report = read_report(out_dir)
    pipeline_section = report.get("pipeline", {})
    stages = pipeline_section.get("stages", {})
    stages[spec.name] = {
        "fingerprint": key,
        "outputs": {
            n: ctx.path(n).stat().st_size
            for n in spec.produced_outputs(ctx.config)
            if ctx.path(n).is_file()
        },
        **figures,
    }
    pipeline_section["stages"] = stages
    update_report(out_dir, "pipeline", pipeline_section)


def run_survey(
    log: Path,
    out_dir: Path,
    *,
    pipeline: Path | str | None = None,
    rig: Path | None = None,
    force: bool = False,
    profiler_topic: str | None = None,
    scanner_topic: str | None = None,
    overrides: Overrides | None = None,
) -> dict[str, Any]:
    """Process one survey end to end (the unit of `lasermap batch`); returns the stage summary.
    ``overrides`` change parameters by section, as `lasermap run --set` does."""
    spec = load_pipeline(pipeline, overrides)
    summary = run_pipeline(
        Path(log),
        Path(out_dir),
        spec,
        sensors=SensorOptions(rig=rig, profiler_topic=profiler_topic, scanner_topic=scanner_topic),
        force=force,
        progress=_silent_progress,
    )
    return {"log": str(log), "out_dir": str(out_dir), "pipeline": spec.name, "stages": summary}


def _ignore(n: int = 1) -> None:
    return None


class _NullProgress(AbstractContextManager[ProgressCallback]):
    def __enter__(self) -> ProgressCallback:
        return _ignore

    def __exit__(self, *exc: object) -> None:
        return None


def _silent_progress(
    description: str, total: int | None, unit: str
) -> AbstractContextManager[ProgressCallback]:
    return _NullProgress()
