"""``lasermap batch``: many surveys, N at a time, locally or on a Dask cluster."""

from __future__ import annotations

from pathlib import Path

import typer

__all__ = ["batch"]


def batch(
    surveys: list[Path] | None = typer.Argument(
        None,
        exists=True,
        help="Logs to process (.bag, ROS 2 bag folder, .mcap); each goes to ROOT/NAME/ "
        "(NAME: the log's file name without extension).",
        show_default=False,
    ),
    root: Path = typer.Option(
        ..., "--output", "-o", file_okay=False, help="Folder receiving one subfolder per survey."
    ),
    jobs: int = typer.Option(1, "--jobs", "-j", min=1, help="Surveys processed at the same time."),
    manifest: Path | None = typer.Option(
        None,
        "--manifest",
        "-m",
        exists=True,
        dir_okay=False,
        help="YAML or CSV list of surveys (log, optional name, rig, pipeline), in addition to "
        "SURVEYS.",
    ),
    pipeline: Path | None = typer.Option(
        None,
        "--pipeline",
        "-p",
        help="Pipeline file or name in pipelines/ for surveys whose manifest entry names none.",
    ),
    rig: Path | None = typer.Option(
        None,
        "--rig",
        exists=True,
        dir_okay=False,
        help="Rig file for surveys whose manifest entry names none.",
    ),
    force: bool = typer.Option(False, "--force", help="Rerun stages that are up to date."),
    executor: str = typer.Option(
        "local",
        "--executor",
        help="local: worker processes on this machine; dask: a Dask distributed cluster "
        "(optional extra lasermap[dask]).",
        rich_help_panel="Cluster",
    ),
    work: str | None = typer.Option(
        None,
        "--work",
        hidden=True,
        help="module:function run per survey instead of the pipeline (same signature as "
        "lasermap_cli.pipeline.run_survey).",
    ),
    assignments: list[str] | None = typer.Option(
        None,
        "--set",
        metavar="SECTION.KEY=VALUE",
        help="Override one parameter of every survey's pipeline (repeatable; the value is YAML).",
    ),
    scheduler: str | None = typer.Option(
        None,
        "--scheduler",
        help="Dask scheduler address (tcp://host:8786); without it a local Dask cluster of "
        "--jobs workers is started. Logs and ROOT must be on storage the workers share.",
        rich_help_panel="Cluster",
    ),
) -> None:
    """Process many surveys, N at a time; one failing survey does not stop the others.

    Writes ROOT/NAME/ per survey (with its batch.log) and ROOT/summary.json (status, one-line
    error, wall time and outputs per survey, rewritten as surveys finish). The exit code is
    non-zero when any survey failed.

    Examples:

        lasermap batch day1/*.bag -o results --jobs 2

        lasermap batch --manifest surveys.yaml -o results --executor dask --scheduler tcp://head:8786
    """
    from dataclasses import replace

    from rich.console import Console
    from rich.table import Table

    from lasermap_cli.batch import SUMMARY_NAME, read_manifest, run_batch, surveys_from_paths
    from lasermap_cli.errors import ConfigError, StageError
    from lasermap_cli.pipeline import load_pipeline, parse_overrides
    from lasermap_cli.progress import progress_bar

    if executor not in ("local", "dask"):
        raise ConfigError(f"unknown --executor '{executor}' (known: local, dask)")
    if scheduler and executor != "dask":
        raise ConfigError("--scheduler needs --executor dask")
    plan = surveys_from_paths(surveys or [], rig=rig, pipeline=pipeline)
    if manifest is not None:
        plan += [
            replace(s, rig=s.rig or rig, pipeline=s.pipeline or pipeline)
            for s in read_manifest(manifest)
        ]
    if not plan:
        raise ConfigError("no surveys given: name logs or a --manifest")
    overrides = parse_overrides(assignments)
    for chosen in {s.pipeline for s in plan}:  # a bad --set fails here, not once per survey
        load_pipeline(chosen, overrides)

    work_function = None
    if work is not None:
        import importlib

        module_name, _, attr = work.partition(":")
        try:
            work_function = getattr(importlib.import_module(module_name), attr)
        except (ImportError, AttributeError, ValueError) as err:
            raise ConfigError(f"--work {work}: not an importable module:function") from err

    with progress_bar("surveys", len(plan), "surveys") as advance:
        results = run_batch(
            plan,
            root,
            jobs=jobs,
            work=work_function,
            executor="dask" if executor == "dask" else "local",
            scheduler=scheduler,
            force=force,
            overrides=overrides or None,
            on_result=lambda _result: advance(1),
        )

    table = Table(title=f"Batch of {len(results)} surveys", title_justify="left")
    for column in ("survey", "status", "wall", "outputs", "error"):
        table.add_column(column, justify="right" if column in ("wall", "outputs") else "left")
    for r in results:
        table.add_row(
            r.name,
            "[green]ok[/]" if r.ok else "[red]failed[/]",
            f"{r.wall_s:.1f} s",
            str(len(r.outputs)),
            r.error or "",
        )
    console = Console()
    console.print(table)
    console.print(f"summary: {Path(root) / SUMMARY_NAME}")
    failed = [r for r in results if not r.ok]
    if failed:
        raise StageError(
            f"{len(failed)} of {len(results)} surveys failed (first: {failed[0].name}: "
            f"{failed[0].error}); see {Path(root) / SUMMARY_NAME}"
        )
