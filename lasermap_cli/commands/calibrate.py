"""``lasermap calibrate``: the 3D sensor's mount from the entropy of the unwound cloud."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from lasermap_cli.commands._options import GATING_FILE, MAX_RANGE, MIN_RANGE, gating_config


def calibrate(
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
        help="Calibrated rig YAML to write (report.json and calibrate.png go beside it).",
    ),
    rig: Path | None = typer.Option(
        None,
        "--rig",
        exists=True,
        dir_okay=False,
        help="Prior rig YAML (default: the log's /tf_static); other sensors are copied through.",
    ),
    params: str | None = typer.Option(
        None,
        "--params",
        help="Comma-separated parameters: x,y,z,roll,pitch,yaw (the mount), time_offset "
        "(the sensor's clock), lean (a walking carrier's forward lean: needs a few seconds "
        "of standing still); default: the mount's six. Those the survey cannot observe are "
        "held at the prior.",
    ),
    scanner_topic: str | None = typer.Option(
        None, help="PointCloud2 (or actuated LaserScan) topic of the 3D sensor (default: detected)."
    ),
    config: Path | None = typer.Option(
        None,
        "--config",
        exists=True,
        dir_okay=False,
        help="YAML overriding the defaults of configs/calibrate.yaml.",
    ),
    gating: Path | None = GATING_FILE,
    min_range: float | None = MIN_RANGE,
    max_range: float | None = MAX_RANGE,
) -> None:
    """Calibrate the 3D sensor's mount relative to base_link by minimising the Rényi quadratic
    entropy of the unwound cloud (closest points, Sheehan et al. 2012) with Powell, coarse to
    fine in the kernel σ; for an actuated lidar also its laser's link on the part the motor
    turns (and the motor's axis when neither the rig nor the tf gives it). Parameters the survey
    cannot observe (e.g. the scanner's height when the rig only yaws) are held at the prior and
    reported. Writes the rig (same schema as the input, every sensor), calibrate.png (a slice
    through the cloud before/after, the entropy per iteration) and the "calibrate" section of
    report.json beside it.

    Example:

        lasermap calibrate survey/survey.bag -t out/trajectory_2d.tum -o out/rig.yaml
    """
    from lasermap_cli.config.base import load_config
    from lasermap_cli.config.calibrate import CalibrateConfig
    from lasermap_cli.io.sensors import SensorOptions
    from lasermap_cli.pipeline import execute
    from lasermap_cli.progress import progress_bar
    from lasermap_cli.stages.calibrate import calibrate as run_calibrate

    overrides: dict[str, Any] = {}
    if params is not None:
        overrides["parameters"] = [p.strip() for p in params.split(",") if p.strip()]
    cfg = load_config(CalibrateConfig, config, **overrides)
    gates = gating_config(gating, min_range, max_range)
    sensors = SensorOptions(rig=rig, scanner_topic=scanner_topic)
    figures = execute(
        "calibrate",
        out.parent,
        lambda: run_calibrate(log, trajectory, out, cfg, sensors, gates, progress=progress_bar),
    )
    final = figures["final"]
    held = figures["held_at_prior"]
    typer.echo(
        f"calibrate: translation {final['translation']} m, rpy {final['rotation_rpy_deg']} deg"
        + (f", held at the prior: {', '.join(held)}" if held else "")
        + f"; {figures['evaluations']} evaluations in {figures['wall_s']:.1f} s → {out}"
    )
