"""``lasermap colorize``: a finished run's cloud coloured from a camera in its log."""

from __future__ import annotations

from pathlib import Path

import typer

__all__ = ["colorize"]


def colorize(
    out_dir: Path = typer.Argument(
        ...,
        exists=True,
        file_okay=False,
        help="A finished run folder (cloud.laz, trajectory.tum, report.json).",
    ),
    camera_topic: str = typer.Option(
        ..., help="sensor_msgs/Image (rgb8, bgr8, mono8) or CompressedImage (JPEG/PNG) topic."
    ),
    out: Path | None = typer.Option(
        None,
        "--out",
        "-o",
        help="Coloured cloud: .laz/.las (RGB) or .ply (default OUT/cloud_rgb.laz).",
    ),
    log: Path | None = typer.Option(
        None, exists=True, help="The log (default: the one OUT/report.json names)."
    ),
    rig: Path | None = typer.Option(
        None, exists=True, dir_okay=False, help="Rig file (its base_frame; default base_link)."
    ),
    camera_info_topic: str | None = typer.Option(
        None,
        help="CameraInfo topic (default: camera_info beside the image topic, or the only one).",
    ),
    window: float = typer.Option(
        1.0, min=0.01, help="Images within this of a point's time may colour it, s."
    ),
    views: int = typer.Option(3, min=1, max=16, help="Views blended per point."),
    max_depth: float = typer.Option(10.0, min=0.1, help="Farthest point coloured, m."),
    time_offset: float = typer.Option(
        0.0, help="Added to the image stamps (camera clock → log clock), s."
    ),
) -> None:
    """Colour a run's cloud from a camera (paper 001): each point takes the colours of the
    images near its time, projected with the camera's pose (trajectory × the camera's tf
    extrinsic) through its CameraInfo lens (plumb-bob, rational polynomial, equidistant);
    points behind a nearer surface (a z-buffer per image) take none; views are blended by
    incidence and distance. Writes LAS/LAZ with RGB or PLY with colours, plus colour_views.

    Example:

        lasermap colorize runs/survey --camera-topic /camera/color/image_raw -o cloud_rgb.laz
    """
    from lasermap_cli.colour import ColourParams
    from lasermap_cli.progress import progress_bar
    from lasermap_cli.tools.colorize import colorize_run

    params = ColourParams(window=window, views=views, max_depth=max_depth, time_offset=time_offset)
    with progress_bar("colorize", None, "images") as advance:
        result = colorize_run(
            out_dir,
            camera_topic=camera_topic,
            output=out,
            log_path=log,
            rig=rig,
            camera_info=camera_info_topic,
            params=params,
            progress=advance,
        )
    share = result.coloured / result.points if result.points else 0.0
    typer.echo(
        f"colorize: {result.coloured} of {result.points} points coloured ({share:.0%}) from "
        f"{result.images} images [{result.camera_frame}], {result.occluded} point-views "
        f"occluded, {result.colour_s:.1f} s → {result.out}"
    )
