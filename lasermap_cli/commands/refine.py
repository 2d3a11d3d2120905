"""``lasermap refine``: semi-rigid SLAM — a 6-DoF pose per scanner slice until the cloud agrees."""

from __future__ import annotations

from pathlib import Path

import typer

from lasermap_cli.commands._options import GATING_FILE, MAX_RANGE, MIN_RANGE, gating_config


def refine(
    log: Path = typer.Argument(
        ..., exists=True, help="ROS 1 .bag, ROS 2 bag folder or .mcap file."
    ),
    trajectory: Path = typer.Option(
        ...,
        "--trajectory",
        "-t",
        exists=True,
        dir_okay=False,
        help="Input trajectory of base_link in map (TUM), e.g. OUT/trajectory_2d.tum.",
    ),
    out: Path = typer.Option(..., "--out", "-o", help="Output folder (created if missing)."),
    rig: Path | None = typer.Option(
        None,
        "--rig",
        exists=True,
        dir_okay=False,
        help="Rig YAML (e.g. a calibrated OUT/rig.yaml); its 'scanner' extrinsic replaces /tf_static.",
    ),
    scanner_topic: str | None = typer.Option(
        None, help="PointCloud2 topic of the 3D scanner (default: the rig's, else detected)."
    ),
    config: Path | None = typer.Option(
        None,
        "--config",
        exists=True,
        dir_okay=False,
        help="YAML overriding the defaults of configs/refine.yaml.",
    ),
    gating: Path | None = GATING_FILE,
    min_range: float | None = MIN_RANGE,
    max_range: float | None = MAX_RANGE,
) -> None:
    """Deform the whole trajectory in 6 DoF until the cloud agrees with itself (Elseberg,
    Borrmann, Nüchter: 6DOF semi-rigid SLAM). Every scanner slice gets its own pose; closest
    points recorded far apart in time, the original slice-to-slice motion and a floor plane are
    balanced in one sparse least-squares problem, re-paired until it converges. Writes
    OUT/trajectory.tum (one pose per slice), OUT/cloud.laz (the points of the unwound cloud,
    placed by the refined poses), OUT/refine_top.png and OUT/refine_section.png (before/after)
    and the "refine" section of OUT/report.json.

    Example:

        lasermap refine survey/survey.bag -t out/trajectory_2d.tum --rig out/rig.yaml -o out
    """
    from lasermap_cli.config.base import load_config
    from lasermap_cli.config.refine import RefineConfig
    from lasermap_cli.io.sensors import SensorOptions
    from lasermap_cli.pipeline import execute
    from lasermap_cli.progress import progress_bar
    from lasermap_cli.stages.refine import refine as run_refine

    cfg = load_config(RefineConfig, config)
    gates = gating_config(gating, min_range, max_range)
    sensors = SensorOptions(rig=rig, scanner_topic=scanner_topic)
    figures = execute(
        "refine",
        out,
        lambda: run_refine(log, trajectory, out, cfg, sensors, gates, progress=progress_bar),
    )
    iterations = figures["iterations"]
    last = iterations[-1] if iterations else {}
    typer.echo(
        f"refine: {figures['slices']} slices, {figures['links']} links, "
        f"residual {figures['rms_before_mm']:.1f} → {last.get('rms_m', 0.0) * 1000:.1f} mm, "
        f"{figures['wall_s']:.0f} s → {out}"
    )
