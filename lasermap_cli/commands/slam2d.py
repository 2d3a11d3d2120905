"""``lasermap slam2d``: the planar trajectory and 2D map of the horizontal profiler."""

from __future__ import annotations

from pathlib import Path

import typer


def slam2d(
    log: Path = typer.Argument(
        ...,
        exists=True,
        help="ROS 1 .bag, ROS 2 bag folder, .mcap file or CARMEN log (.log/.clf[.gz]).",
    ),
    out: Path = typer.Option(..., "--out", "-o", help="Output folder (created if missing)."),
    profiler_topic: str | None = typer.Option(
        None, help="LaserScan topic of the horizontal profiler (default: detected)."
    ),
    config: Path | None = typer.Option(
        None,
        "--config",
        exists=True,
        dir_okay=False,
        help="YAML overriding the defaults of configs/slam2d.yaml.",
    ),
    rig: Path | None = typer.Option(
        None,
        "--rig",
        exists=True,
        dir_okay=False,
        help="Rig YAML; its 'profiler' extrinsic replaces the log's /tf_static.",
    ),
    odometry_topic: str | None = typer.Option(
        None,
        help="nav_msgs/Odometry topic of the prior (default: the log's only one, else /tf "
        "odom → base_link when present; config use_odometry: false turns it off).",
    ),
    allow_partial: bool = typer.Option(
        False,
        "--allow-partial",
        help="Keep a run that lost track (warned) instead of failing with exit code 5.",
    ),
) -> None:
    """Track the horizontal profiler with a TSD-grid SLAM (RANSAC + point-to-line ICP, no IMU or
    odometry needed; wheel odometry in the log becomes the motion prior), close loops between
    submaps, and write OUT/trajectory_2d.tum (base_link in map at each scan's mid time),
    OUT/map_2d.pgm + map_2d.yaml (map_server), OUT/map_2d.png and the "slam2d" section of
    OUT/report.json.

    Example:

        lasermap slam2d survey/survey.bag -o out --config configs/slam2d.yaml
    """
    from lasermap_cli.config.base import load_config
    from lasermap_cli.config.slam2d import Slam2dConfig
    from lasermap_cli.io.sensors import SensorOptions
    from lasermap_cli.pipeline import execute
    from lasermap_cli.progress import progress_bar
    from lasermap_cli.stages.slam2d import slam2d as run_slam2d

    cfg = load_config(
        Slam2dConfig,
        config,
        odometry_topic=odometry_topic,
        allow_partial=True if allow_partial else None,
    )
    sensors = SensorOptions(rig=rig, profiler_topic=profiler_topic)
    figures = execute(
        "slam2d", out, lambda: run_slam2d(log, out, cfg, sensors, progress=progress_bar)
    )
    typer.echo(
        f"slam2d: {figures['scans']} scans, {figures['matched']} matched, "
        f"{figures['failed_count']} failed, {figures['loop_closures']} loop closures, "
        f"{figures['scans_per_s']:.0f} scans/s → {out}"
    )
