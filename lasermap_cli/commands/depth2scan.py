"""``lasermap depth2scan``: virtual 2D laser scans from a depth camera, written into a log copy."""

from __future__ import annotations

from pathlib import Path

import typer

__all__ = ["depth2scan"]


def _floats(text: str, count: int, option: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != count:
        raise typer.BadParameter(f"{option} takes {count} comma-separated numbers, not {text!r}")
    return values


def depth2scan(
    log: Path = typer.Argument(
        ..., exists=True, help="ROS 1 .bag, ROS 2 bag folder or .mcap file with depth images."
    ),
    out: Path = typer.Option(..., "--out", "-o", help="Output log: OUT.bag or OUT.mcap."),
    depth_topic: str = typer.Option(
        ..., help="sensor_msgs/Image (16UC1, 32FC1) or CompressedImage (PNG depth) topic."
    ),
    virtual_frame: str | None = typer.Option(
        None, help="Put the virtual laser on this tf frame (e.g. the robot's laser)."
    ),
    virtual_pose: str | None = typer.Option(
        None,
        help="x,y,z,roll,pitch,yaw (m, deg) of a new virtual laser frame in --base-frame "
        "(a static tf is added). Default without either: the camera's origin, levelled.",
    ),
    band: float = typer.Option(0.05, min=0.0001, help="Half height ε of the scan band, m."),
    fov: str = typer.Option("-60,60", help="First and last beam's angle, deg."),
    beams: int = typer.Option(240, min=2, help="Beams (angular bins) per scan."),
    footprint: float = typer.Option(
        1.0,
        min=0.01,
        max=1.0,
        help="Prefer the nearest point within this fraction of a bin around its centre ray "
        "(1: the whole bin, paper 003; 0.25 draws walls seen at a grazing angle truer).",
    ),
    depth_min: float = typer.Option(0.5, min=0.0, help="Nearest valid depth, m."),
    depth_max: float = typer.Option(4.5, min=0.01, help="Farthest valid depth, m."),
    scan_topic: str | None = typer.Option(
        None, help="LaserScan topic to write (default /<frame>/depth_scan)."
    ),
    frame_id: str = typer.Option(
        "virtual_laser", help="Frame of the scans with --virtual-pose or the default pose."
    ),
    camera_info_topic: str | None = typer.Option(
        None,
        help="CameraInfo topic (default: camera_info beside the depth topic, or the only one).",
    ),
    base_frame: str = typer.Option("base_link", help="The robot's body frame in tf."),
) -> None:
    """Extract virtual 2D laser scans from depth images at any virtual laser pose (paper 003):
    each pixel back-projected with the CameraInfo (plumb-bob undistortion), moved into the
    virtual laser frame, kept within ±band of its xy plane, the nearest per angular bin
    (+inf: none). Writes every message of LOG plus the sensor_msgs/LaserScan topic (the
    images' stamps, time_increment 0) into OUT, ready for `lasermap slam2d --profiler-topic`.

    Example:

        lasermap depth2scan survey.bag --depth-topic /camera/depth/image_raw
            --virtual-pose 0.12,0,0.08,0,0,0 -o rgbd.bag
    """
    import math

    from lasermap_cli.depth2scan import VirtualScanParams
    from lasermap_cli.io.atomic import check_output_file
    from lasermap_cli.io.logwriter import output_typestore
    from lasermap_cli.progress import progress_bar
    from lasermap_cli.tools.rgbd import VirtualPose, depth_to_scans, pose_matrix

    if virtual_frame is not None and virtual_pose is not None:
        raise typer.BadParameter("pass --virtual-frame or --virtual-pose, not both")
    lo, hi = _floats(fov, 2, "--fov")
    if not hi > lo or depth_max <= depth_min:
        raise typer.BadParameter("--fov and --depth-min/--depth-max need first < last")
    output_typestore(out)  # the suffix names a format we write
    check_output_file(out)
    if virtual_frame is not None:
        pose = VirtualPose(frame=virtual_frame, existing=True)
    elif virtual_pose is not None:
        values = _floats(virtual_pose, 6, "--virtual-pose")
        pose = VirtualPose(frame=frame_id, T_base_virtual=pose_matrix(values))
    else:
        pose = VirtualPose(frame=frame_id)
    params = VirtualScanParams(
        band=band,
        angle_min=math.radians(lo),
        angle_max=math.radians(hi),
        beams=beams,
        depth_min=depth_min,
        depth_max=depth_max,
        footprint=footprint,
    )
    with progress_bar("depth2scan", None, "msgs") as advance:
        result = depth_to_scans(
            log,
            out,
            depth_topic=depth_topic,
            pose=pose,
            params=params,
            scan_topic=scan_topic,
            camera_info=camera_info_topic,
            base_frame=base_frame,
            progress=advance,
        )
    rate = result.frames / result.convert_s if result.convert_s > 0 else float("inf")
    typer.echo(
        f"depth2scan: {result.frames} depth images → {result.scan_topic} [frame {result.frame}], "
        f"{result.returns_per_scan:.0f} returns per scan, {rate:.0f} images/s converted; "
        f"{result.messages} messages → {result.out}"
    )
