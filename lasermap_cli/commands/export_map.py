"""``lasermap export-map``: a survey's cloud (or any cloud file) to LAS/LAZ, PLY, PCD or E57,
with optional filters, dynamic-point removal, a navigation map, floor/ceiling grids, a 3D
occupancy grid and a KITTI/TUM trajectory."""

from __future__ import annotations

from pathlib import Path

import typer

__all__ = ["export_map"]


def _parse_crop(text: str | None) -> list[float] | None:
    from lasermap_cli.errors import ConfigError

    if text is None:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError as err:
        raise ConfigError(
            f"--crop needs six numbers xmin,ymin,zmin,xmax,ymax,zmax, got '{text}'"
        ) from err
    if len(values) != 6:
        raise ConfigError(f"--crop needs six numbers xmin,ymin,zmin,xmax,ymax,zmax, got '{text}'")
    return values


def export_map(
    source: Path = typer.Argument(
        ...,
        help="A survey output folder (uses OUT/cloud.laz, else OUT/cloud_unwound.laz) or a cloud file (.laz .las .ply .pcd .e57).",
    ),
    format: str | None = typer.Option(
        None,
        "--format",
        "-f",
        help="laz | las | ply | pcd | e57 (default: from -o, else laz); octomap: only the 3D "
        "occupancy grid (as --occupancy3d, no cloud file).",
    ),
    output: Path | None = typer.Option(
        None,
        "--output",
        "-o",
        help="Cloud file to write (default: OUT/map.FORMAT, or beside the input file).",
    ),
    voxel: float | None = typer.Option(
        None, "--voxel", help="Voxel down-sampling edge, m (one real point per voxel)."
    ),
    crop: str | None = typer.Option(
        None, "--crop", help="Keep points in xmin,ymin,zmin,xmax,ymax,zmax (m)."
    ),
    remove_outliers: bool | None = typer.Option(
        None, "--remove-outliers/--keep-outliers", help="Statistical outlier removal (open3d)."
    ),
    fields: str | None = typer.Option(
        None,
        "--fields",
        help="Per-point fields besides xyz, comma-separated: intensity,time,slice,beam.",
    ),
    dynamic_removal: bool | None = typer.Option(
        None,
        "--dynamic-removal/--no-dynamic-removal",
        help="Drop points that other passes saw as free space (people walking by); needs the "
        "trajectory. The navigation map then takes one band point per cell as an obstacle.",
    ),
    dynamic_action: str | None = typer.Option(
        None,
        "--dynamic-action",
        help="With --dynamic-removal: drop the points (default) or classify them "
        "(kept with LAS classification 64, left out of the maps).",
    ),
    occupancy: bool | None = typer.Option(
        None,
        "--occupancy/--no-occupancy",
        help="Also write the navigation map OUT/occupancy.pgm/.yaml/.png from the cloud.",
    ),
    occupancy_out: Path | None = typer.Option(
        None,
        "--occupancy-out",
        help="Stem of the navigation map files (default: OUT/occupancy).",
        rich_help_panel="Navigation map",
    ),
    resolution: float | None = typer.Option(
        None, "--resolution", help="Navigation map cell size, m.", rich_help_panel="Navigation map"
    ),
    robot_height: float | None = typer.Option(
        None,
        "--robot-height",
        help="Robot height above the floor, m.",
        rich_help_panel="Navigation map",
    ),
    step_height: float | None = typer.Option(
        None,
        "--step-height",
        help="Highest step the robot drives over, m.",
        rich_help_panel="Navigation map",
    ),
    follow_floor: bool | None = typer.Option(
        None,
        "--follow-floor/--flat-floor",
        help="Grow the navigation map's floor cell by cell (ramps, steps up to --step-height).",
        rich_help_panel="Navigation map",
    ),
    floor_ceiling: bool | None = typer.Option(
        None,
        "--floor-ceiling/--no-floor-ceiling",
        help="Also write OUT/floor.pgm/.yaml and OUT/ceiling.pgm/.yaml: per cell the floor height "
        "and the lowest surface above the robot (16-bit PGM, z = height_offset + (v-1)·"
        "height_scale from the YAML, v = 0 unknown).",
        rich_help_panel="Floor and ceiling",
    ),
    occupancy3d: bool | None = typer.Option(
        None,
        "--occupancy3d/--no-occupancy3d",
        help="Also write the 3D occupancy grid by ray casting every point from the scanner: "
        "OUT/occupancy3d.bt (OctoMap), .npz (state −1/0/1, log_odds, origin, resolution) and "
        "occupancy3d_occupied.ply (occupied voxel centres); needs the trajectory.",
        rich_help_panel="3D occupancy",
    ),
    voxel3d: float | None = typer.Option(
        None,
        "--voxel3d",
        help="3D occupancy voxel edge, m (default 0.1).",
        rich_help_panel="3D occupancy",
    ),
    max_range3d: float | None = typer.Option(
        None,
        "--max-range3d",
        help="3D occupancy: rays are cut here and end without a hit, m (default 30).",
        rich_help_panel="3D occupancy",
    ),
    trajectory_format: str | None = typer.Option(
        None,
        "--trajectory-format",
        help="Also write the trajectory: kitti (trajectory_kitti.txt + times) or tum.",
        rich_help_panel="Poses",
    ),
    trajectory: Path | None = typer.Option(
        None,
        "--trajectory",
        help="TUM trajectory of base_link (default: OUT/trajectory.tum, else OUT/trajectory_2d.tum).",
        rich_help_panel="Poses",
    ),
    rig: Path | None = typer.Option(
        None,
        "--rig",
        help="Rig YAML with the scanner mount (default: OUT/rig.yaml).",
        rich_help_panel="Poses",
    ),
    config: Path | None = typer.Option(
        None,
        "--config",
        "-c",
        help="Export parameters (YAML, see configs/export.yaml).",
    ),
) -> None:
    """Export a survey's cloud (or any cloud file) to LAS/LAZ, PLY, PCD or E57; optionally filter
    it, remove moving people, and write a navigation map, floor/ceiling grids, a 3D occupancy
    grid and a KITTI trajectory.

    LAS/LAZ are LAS 1.4 point format 6: gps_time = log time, point source id = slice mod 65536,
    0.1 mm coordinate scale. The 3D occupancy is OctoMap's inverse sensor model (a hit +0.85,
    a pass −0.41 log-odds) summed over every ray, in one streaming pass over the cloud file
    (before the filters). Examples:

        lasermap export-map survey_out --format ply --voxel 0.02 --occupancy --trajectory-format kitti

        lasermap export-map survey_out --occupancy3d --voxel3d 0.1 --floor-ceiling

        lasermap export-map survey_out --format octomap
    """
    from lasermap_cli.config.base import load_config
    from lasermap_cli.config.export import ExportConfig
    from lasermap_cli.errors import ConfigError, InputError
    from lasermap_cli.io.clouds import CLOUD_FORMATS
    from lasermap_cli.pipeline import Section, execute
    from lasermap_cli.stages.export import export

    # paths are checked here rather than by typer (exists=True), so that a missing file is one
    # lasermap error line with its exit code
    if not source.exists():
        raise InputError(f"no such survey folder or cloud file: {source}")
    for what, path in (("trajectory", trajectory), ("rig", rig)):
        if path is not None and not path.is_file():
            raise InputError(f"{what} file not found: {path}")

    if format is None and output is not None and output.suffix.lower().lstrip(".") in CLOUD_FORMATS:
        format = output.suffix.lower().lstrip(".")
    only_3d = format is not None and format.lower() == "octomap"
    if only_3d:  # the 3D grid is the product: no cloud file is written
        format, occupancy3d = None, True
    if format is not None and format.lower() not in CLOUD_FORMATS:
        known = ", ".join((*CLOUD_FORMATS, "octomap"))
        raise ConfigError(f"unknown format '{format}' (known: {known})")
    field_list = None
    if fields is not None:
        field_list = [f.strip() for f in fields.split(",") if f.strip()]
    cfg = load_config(
        ExportConfig,
        config,
        format=format.lower() if format else None,
        voxel=voxel,
        crop=_parse_crop(crop),
        remove_outliers=remove_outliers,
        fields=field_list,
        dynamic_removal=dynamic_removal,
        dynamic_action=dynamic_action,
        occupancy=occupancy,
        occupancy_resolution=resolution,
        robot_height=robot_height,
        step_height=step_height,
        follow_floor=follow_floor,
        floor_ceiling=floor_ceiling,
        occupancy3d=occupancy3d,
        occupancy3d_resolution=voxel3d,
        occupancy3d_max_range=max_range3d,
        trajectory_format=trajectory_format,
    )

    def work() -> Section:
        return export(
            source,
            cfg,
            output=output,
            trajectory=trajectory,
            rig=rig,
            occupancy_stem=occupancy_out,
            write_points=not only_3d,
        )

    # a survey folder gets the export's section in its report.json; a lone cloud file none
    summary = execute("export", source, work) if source.is_dir() else work()
    counts = summary["counts"]
    if summary["output"] is not None:
        line = f"wrote {counts['output_points']:,} of {counts['input_points']:,} points to {summary['output']}"
        if "dynamic_removed" in counts:
            line += f" ({counts['dynamic_removed']:,} dynamic points removed)"
        typer.echo(line)
    if "occupancy" in summary:
        typer.echo(f"wrote navigation map {summary['occupancy']['yaml']}")
    if "floor_ceiling" in summary:
        grids = summary["floor_ceiling"]
        typer.echo(f"wrote floor and ceiling grids {grids['floor']}, {grids['ceiling']}")
    if "occupancy3d" in summary:
        o3 = summary["occupancy3d"]
        typer.echo(
            f"wrote 3D occupancy {o3['bt']} ({o3['occupied']:,} occupied, {o3['free']:,} free "
            f"voxels of {o3['resolution']:g} m)"
        )
    if "trajectory" in summary:
        typer.echo(f"wrote trajectory {summary['trajectory']['path']}")
    for warning in summary["warnings"]:
        typer.echo(f"warning: {warning}", err=True)
