"""``lasermap run``: one log in, a finished survey out."""

from __future__ import annotations

from pathlib import Path

import typer


def run(
    log: Path = typer.Argument(
        ..., exists=True, help="ROS1 .bag, ROS2 bag folder, .mcap file or CARMEN log."
    ),
    out: Path = typer.Option(..., "--out", "-o", help="Output folder for the survey's results."),
    pipeline: str | None = typer.Option(
        None, "--pipeline", "-p", help="Pipeline file or name in pipelines/ (default: backpack)."
    ),
    rig: Path | None = typer.Option(
        None,
        "--rig",
        exists=True,
        dir_okay=False,
        help="Rig file (configs/rigs/*.yaml) overriding /tf_static.",
    ),
    profiler_topic: str | None = typer.Option(
        None, help="LaserScan topic of the horizontal profiler (detected if omitted)."
    ),
    scanner_topic: str | None = typer.Option(
        None, help="Topic of the 3D scanner (detected if omitted)."
    ),
    force: bool = typer.Option(
        False, "--force", help="Rerun every stage even if its outputs are up to date."
    ),
    start: str | None = typer.Option(
        None, "--from", help="First stage to run (earlier outputs must exist)."
    ),
    until: str | None = typer.Option(None, "--until", help="Last stage to run."),
    odometry_topic: str | None = typer.Option(
        None,
        "--odometry-topic",
        help="nav_msgs/Odometry topic slam2d predicts from (same as --set slam2d.odometry_topic=T).",
    ),
    assignments: list[str] | None = typer.Option(
        None,
        "--set",
        metavar="SECTION.KEY=VALUE",
        help="Override one parameter of the pipeline (repeatable; the value is YAML), e.g. "
        "--set gating.max_range=60 --set refine.iterations=2.",
    ),
) -> None:
    """Process a survey end to end: slam2d → unwind → calibrate → refine → export.

    Stages whose inputs and parameters are unchanged are skipped, so an interrupted run
    continues where it stopped. Outputs (see README): trajectory_2d.tum, map_2d.pgm/.yaml,
    cloud_unwound.laz, rig.yaml, trajectory.tum, cloud.laz, occupancy.pgm/.yaml,
    report.json, report.html.

    Example:

        lasermap run sample_data/survey.bag -o out/sample
    """
    import time

    from rich.console import Console

    from lasermap_cli.io.sensors import SensorOptions
    from lasermap_cli.pipeline import load_pipeline, parse_overrides, run_pipeline

    console = Console(stderr=True, highlight=False)
    overrides = parse_overrides(assignments)
    if odometry_topic is not None:
        overrides.setdefault("slam2d", {})["odometry_topic"] = odometry_topic
    spec = load_pipeline(pipeline, overrides)
    names = list(spec.stages)
    started = time.perf_counter()

    def on_stage(name: str, status: str) -> None:
        index = names.index(name) + 1
        elapsed = time.perf_counter() - started
        console.print(f"[{elapsed:7.1f} s] stage {index}/{len(names)} {name}: {status}")

    summary = run_pipeline(
        log,
        out,
        spec,
        sensors=SensorOptions(rig=rig, profiler_topic=profiler_topic, scanner_topic=scanner_topic),
        force=force,
        start=start,
        until=until,
        on_stage=on_stage,
    )
    from lasermap_cli.report_html import write_report_html

    html = write_report_html(out)
    total = time.perf_counter() - started
    ran = [n for n, s in summary.items() if s["status"] == "done"]
    console.print(
        f"done in {total:.1f} s ({len(ran)} stage(s) run, {len(summary) - len(ran)} up to date): {html}"
    )
