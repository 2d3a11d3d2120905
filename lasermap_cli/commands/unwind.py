"""``lasermap unwind``: every point of the 3D sensor into the map frame at its own time."""

from __future__ import annotations

from pathlib import Path

import typer

from lasermap_cli.commands._options import GATING_FILE, MAX_RANGE, MIN_RANGE, gating_config


def unwind(
    log: Path = typer.Argument(
        ..., exists=True, help="ROS 1 .bag, ROS 2 bag folder or .mcap file."
    ),
    trajectory: Path = typer.Option(
        ...,
        "--trajectory",
        "-t",
        exists=True,
        dir_okay=False,
        help="TUM trajectory of base_link in map (e.g. OUT/trajectory_2d.tum).",
    ),
    out: Path = typer.Option(
        ...,
        "--out",
        "-o",
        dir_okay=False,
        help="Cloud to write: .laz, .las, .ply, .pcd or .e57 (report.json goes beside it).",
    ),
    rig: Path | None = typer.Option(
        None,
        "--rig",
        exists=True,
        dir_okay=False,
        help="Rig YAML; its 'scanner' (or 'actuated') mount replaces the log's /tf_static.",
    ),
    scanner_topic: str | None = typer.Option(
        None, help="PointCloud2 (or actuated LaserScan) topic of the 3D sensor (default: detected)."
    ),
    config: Path | None = typer.Option(
        None,
        "--config",
        exists=True,
        dir_okay=False,
        help="YAML overriding the defaults of configs/unwind.yaml.",
    ),
    gating: Path | None = GATING_FILE,
    min_range: float | None = MIN_RANGE,
    max_range: float | None = MAX_RANGE,
) -> None:
    """Unwind the rotating scanner (or actuated lidar): each point goes to the map with
    T_map_base(t)·T_base_scanner·p at its own time t (trajectory Slerp + linear; an actuated
    lidar's point through its motor at t first), after range gating and the carrier's blind
    sector; points outside the trajectory's time span are dropped and counted. Streams in
    batches (bounded memory) and writes the cloud with time, intensity, slice and beam per
    point, plus the "unwind" section of report.json beside it.

    Example:

        lasermap unwind survey/survey.bag -t out/trajectory_2d.tum -o out/cloud_unwound.laz
    """
    from lasermap_cli.config.base import load_config
    from lasermap_cli.config.unwind import UnwindConfig
    from lasermap_cli.errors import ConfigError
    from lasermap_cli.io.sensors import SensorOptions
    from lasermap_cli.pipeline import execute
    from lasermap_cli.progress import progress_bar
    from lasermap_cli.stages.unwind import unwind as run_unwind

    cfg = load_config(UnwindConfig, config)
    if cfg.rig == "calibrated":
        raise ConfigError("rig: calibrated is for pipelines; pass the calibrated rig with --rig")
    gates = gating_config(gating, min_range, max_range)
    sensors = SensorOptions(rig=rig, scanner_topic=scanner_topic)
    figures = execute(
        "unwind",
        out.parent,
        lambda: run_unwind(log, trajectory, out, cfg, sensors, gates, progress=progress_bar),
    )
    typer.echo(
        f"unwind: {figures['points_out']:,} of {figures['points_in']:,} points "
        f"({figures['dropped_outside_trajectory']:,} outside the trajectory, "
        f"{figures['dropped_range']:,} by range, {figures['dropped_blind_sector']:,} in the blind "
        f"sector), {figures['points_per_s']:,.0f} points/s → {out}"
    )
