"""``lasermap surfel-map``: a survey's cloud to a 3D surfel map (PLY), optionally with the
navigation map derived from it."""

from __future__ import annotations

from pathlib import Path

import typer

__all__ = ["surfel_map"]

_NAV = "Navigation map"


def surfel_map(
    source: Path = typer.Argument(
        ...,
        help="A survey output folder (OUT/cloud.laz + OUT/trajectory.tum, OUT/rig.yaml if any) "
        "or a cloud file (.laz .las .ply .pcd .e57, with --trajectory).",
    ),
    output: Path | None = typer.Option(
        None,
        "--output",
        "-o",
        help="Surfel PLY to write (default: OUT/surfels.ply, or CLOUD_surfels.ply beside a file).",
    ),
    voxel: float = typer.Option(0.1, "--voxel", min=0.005, help="Voxel edge, m."),
    min_points: int = typer.Option(
        4, "--min-points", min=4, help="Fewest points of a surfel (3 always lie in a plane)."
    ),
    trajectory: Path | None = typer.Option(
        None,
        "--trajectory",
        "-t",
        help="TUM trajectory of base_link (default: OUT/trajectory.tum, else trajectory_2d.tum).",
    ),
    rig: Path | None = typer.Option(
        None, "--rig", help="Rig YAML with the scanner mount (default: OUT/rig.yaml)."
    ),
    nav_map: Path | None = typer.Option(
        None,
        "--nav-map",
        help="Also write the navigation map PREFIX.pgm/.yaml/.png from the surfels.",
        rich_help_panel=_NAV,
    ),
    subdivision: int = typer.Option(
        2, "--subdivision", min=1, help="Map cells per voxel edge.", rich_help_panel=_NAV
    ),
    robot_height: float = typer.Option(
        1.0, "--robot-height", min=0.05, help="Robot height, m.", rich_help_panel=_NAV
    ),
    step_height: float = typer.Option(
        0.1,
        "--step-height",
        min=0.0,
        help="Highest step (and border gap) the robot drives over, m.",
        rich_help_panel=_NAV,
    ),
    max_slope: float = typer.Option(
        15.0,
        "--max-slope",
        min=0.0,
        max=60.0,
        help="Steepest floor surfel, deg.",
        rich_help_panel=_NAV,
    ),
) -> None:
    """Build a 3D surfel map (per voxel: mean, covariance, normal, planarity, point count, view
    directions) from a survey's cloud in one streaming pass, written as binary PLY (open3d reads
    its points and normals). Optionally derive the robot's navigation map by region growing over
    the floor surfels (map_server PGM + YAML). Example:

        lasermap surfel-map survey_out -o survey_out/surfels.ply --nav-map survey_out/nav_surfels
    """
    from lasermap_cli.maps.surfel_navigation import SurfelNavigationParams
    from lasermap_cli.progress import progress_bar
    from lasermap_cli.surfels import SurfelParams
    from lasermap_cli.tools.surfel_map import make_surfel_map, surfel_inputs

    inputs = surfel_inputs(source, output=output, trajectory=trajectory, rig=rig)
    with progress_bar("surfels", inputs.points, "points") as advance:
        summary = make_surfel_map(
            inputs,
            SurfelParams(voxel_size=voxel, min_points=min_points),
            nav_stem=nav_map,
            nav_params=SurfelNavigationParams(
                subdivision=subdivision,
                robot_height=robot_height,
                step_height=step_height,
                max_slope_deg=max_slope,
            ),
            progress=advance,
        )
    typer.echo(
        f"wrote {summary['surfels']:,} surfels of {summary['points']:,} points to "
        f"{summary['output']} in {summary['build_s']:.1f} s"
    )
    if "navigation" in summary:
        typer.echo(f"wrote navigation map {summary['navigation']['yaml']}")
    for warning in summary["warnings"]:
        typer.echo(f"warning: {warning}", err=True)
