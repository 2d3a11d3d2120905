"""``lasermap localize``: Monte Carlo localisation of a second log in a surfel map."""

from __future__ import annotations

from pathlib import Path

import typer

__all__ = ["localize"]

_FILTER = "Filter"


def localize(
    log: Path = typer.Argument(..., exists=True, help="The log to localise (bag, ROS2, MCAP)."),
    map_source: Path = typer.Option(
        ...,
        "--map",
        "-m",
        exists=True,
        help="The surfel map: a PLY from `lasermap surfel-map`, or a survey folder holding "
        "surfels.ply (its trajectory.tum then gives base_link's height).",
    ),
    out: Path = typer.Option(
        ..., "--out", "-o", file_okay=False, help="Output folder (created if missing)."
    ),
    init: str | None = typer.Option(
        None,
        "--init",
        metavar="X,Y,YAW",
        help="Known start of base_link in the map: x, y in m, yaw in deg (tracking).",
    ),
    global_start: bool = typer.Option(
        False, "--global", help="Start from particles spread over the map's floor."
    ),
    model: str = typer.Option(
        "3d", "--model", help="3d: scanner points against surfels; 2d: profiler beams."
    ),
    rig: Path | None = typer.Option(
        None, "--rig", exists=True, help="Rig YAML (default: the log's /tf_static)."
    ),
    base_z: float | None = typer.Option(
        None,
        "--base-z",
        help="base_link's height in the map frame, m (default: the map survey's trajectory, "
        "else 0: the map frame starts at base_link).",
    ),
    odometry_topic: str | None = typer.Option(
        None,
        "--odometry-topic",
        help="nav_msgs/Odometry topic (default: the log's only one; none: slam2d tracking).",
    ),
    particles: int = typer.Option(
        500, "--particles", min=10, help="Particles while tracking.", rich_help_panel=_FILTER
    ),
    global_particles: int = typer.Option(
        5000,
        "--global-particles",
        min=10,
        help="Particles of a global start until it converges.",
        rich_help_panel=_FILTER,
    ),
    seed: int = typer.Option(0, "--seed", help="Random seed.", rich_help_panel=_FILTER),
    no_recovery: bool = typer.Option(
        False,
        "--no-recovery",
        help="Never inject random particles when the likelihood collapses.",
        rich_help_panel=_FILTER,
    ),
) -> None:
    """Localise base_link of LOG in a 3D surfel map with a particle filter (paper 004): motion
    from wheel odometry when the log has it, else from slam2d's tracking of the profiler;
    weights from the scanner's points against the surfels (3d) or the profiler's beams (2d).
    Writes OUT/trajectory_localized.tum and the `localize` section of OUT/report.json
    (per-update timing and particle spread). Example:

        lasermap localize walk2/survey.bag --map survey_out -o walk2_loc --init 0,0,0
    """
    import math
    from dataclasses import replace

    from lasermap_cli.errors import ConfigError
    from lasermap_cli.localize import MclParams
    from lasermap_cli.progress import progress_bar
    from lasermap_cli.tools.localization import localize_log

    if (init is None) == (not global_start):
        raise ConfigError("give either --init X,Y,YAW (tracking) or --global")
    start = None
    if init is not None:
        try:
            x, y, yaw = (float(v) for v in init.split(","))
        except ValueError:
            raise ConfigError(f"--init takes X,Y,YAW (m, m, deg), not {init!r}") from None
        start = (x, y, math.radians(yaw))
    params = replace(
        MclParams(),
        particles=particles,
        global_particles=global_particles,
        seed=seed,
        recovery=not no_recovery,
    )
    with progress_bar("localize", None, "updates") as advance:
        section = localize_log(
            log,
            map_source,
            out,
            model=model,
            start=start,
            params=params,
            rig=rig,
            base_z=base_z,
            odometry_topic=odometry_topic,
            progress=advance,
        )
    typer.echo(
        f"localised {section['updates']} updates ({section['model']} model) in "
        f"{section['wall_s']:.1f} s ({section['real_time_factor']:.1f}× real time), median "
        f"{section['update_ms']['median']:.1f} ms per update; wrote {out}/trajectory_localized.tum"
    )
