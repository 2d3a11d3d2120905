"""``lasermap simulate``: write a simulated backpack survey (log + ground truth)."""

from __future__ import annotations

from pathlib import Path

import typer

__all__ = ["simulate"]


def simulate(
    out: Path = typer.Option(
        ..., "--out", "-o", file_okay=False, help="Output folder (created if missing)."
    ),
    preset: str = typer.Option(
        "sample", "--preset", "-p", help="Survey size: tiny (tests), sample (40 s), paper (185 s)."
    ),
    fmt: str = typer.Option(
        "bag", "--format", "-f", help="Log format: bag (ROS1), ros2 (ROS2 bag folder), mcap."
    ),
    seed: int | None = typer.Option(None, "--seed", help="Random seed (default: the preset's, 0)."),
    duration: float | None = typer.Option(
        None, "--duration", min=1.0, help="Survey length in seconds (default: the preset's)."
    ),
    people: int | None = typer.Option(
        None, "--people", min=0, help="People walking through the scene (default: the preset's)."
    ),
    variant: str = typer.Option(
        "rotating",
        "--variant",
        help="3D sensor: rotating (Riegl-like scanner) or actuated (2D lidar on a motor).",
    ),
    route: str | None = typer.Option(
        None,
        "--route",
        help="Walk: atrium (13 m lap), east (45 m loop), tour (212 m), auto (fits the duration).",
        rich_help_panel="Walk options",
    ),
    scene_seed: int | None = typer.Option(
        None,
        "--scene-seed",
        help="A second walk through the scene of the survey made with --seed SCENE_SEED (same "
        "preset, --duration and --route): its ground truth is in that survey's world frame, "
        "--seed draws the start on the route, the direction, the people and the noise.",
        rich_help_panel="Walk options",
    ),
    scene_route: str | None = typer.Option(
        None,
        "--scene-route",
        help="The first walk's --route when the second walk takes another (default: the same).",
        rich_help_panel="Walk options",
    ),
    odometry_rate: float | None = typer.Option(
        None,
        "--odometry-rate",
        min=0.0,
        max=200.0,
        help="Wheel odometry on /odom at this rate, Hz, with drift (default 0: none, as a "
        "walking rig has none).",
        rich_help_panel="Walk options",
    ),
    profiler_tilt: str | None = typer.Option(
        None,
        "--profiler-tilt",
        metavar="ROLL,PITCH",
        help="The profiler as built is tilted by this, deg; its /tf_static says level "
        "(default 0,0).",
        rich_help_panel="Rig options",
    ),
    scanner_clock_offset: float | None = typer.Option(
        None,
        "--scanner-clock-offset",
        min=-0.5,
        max=0.5,
        help="The 3D sensor's stamps run ahead of the profiler's by this, s (default 0).",
        rich_help_panel="Rig options",
    ),
    hard_cases: bool = typer.Option(
        False,
        "--hard-cases",
        help="Add partitions below the ceiling, glass panels (no return), a railing and open "
        "doors to the building (what 2D maps from a 3D cloud get wrong).",
        rich_help_panel="Walk options",
    ),
    depth_camera: bool = typer.Option(
        False,
        "--depth-camera",
        help="Add a Kinect-v2-like depth camera (Image 32FC1 + CameraInfo on /camera/depth/…, "
        "its tf) for `lasermap depth2scan`.",
        rich_help_panel="Depth camera",
    ),
    depth_size: str = typer.Option(
        "512x424", "--depth-size", help="Its image size WxH, px.", rich_help_panel="Depth camera"
    ),
    depth_rate: float = typer.Option(
        30.0,
        "--depth-rate",
        min=0.1,
        max=30.0,
        help="Its frames per second (each costs a ray cast per pixel).",
        rich_help_panel="Depth camera",
    ),
    rgb_camera: bool = typer.Option(
        False,
        "--rgb-camera",
        help="Add a colour camera (78° pinhole with plumb-bob distortion, Image + CameraInfo on "
        "/camera/color/…, its tf) for `lasermap colorize`.",
        rich_help_panel="Colour camera",
    ),
    rgb_size: str = typer.Option(
        "192x108", "--rgb-size", help="Its image size WxH, px.", rich_help_panel="Colour camera"
    ),
    rgb_rate: float = typer.Option(
        10.0,
        "--rgb-rate",
        min=0.1,
        max=60.0,
        help="Its frames per second.",
        rich_help_panel="Colour camera",
    ),
    rgb_encoding: str = typer.Option(
        "rgb8",
        "--rgb-encoding",
        help="rgb8, bgr8, mono8 (Image) or jpeg, png (CompressedImage).",
        rich_help_panel="Colour camera",
    ),
    compression: str = typer.Option(
        "none",
        "--compression",
        help="bag: none|lz4|bz2 chunks; ros2: none|zstd; mcap: none|lz4|zstd.",
        rich_help_panel="Log options",
    ),
    storage: str = typer.Option(
        "mcap",
        "--storage",
        help="ROS2 bag storage: mcap or sqlite3.",
        rich_help_panel="Log options",
    ),
) -> None:
    """Simulate a walk through a building with a 2D profiler and a rotating 3D scanner.

    Writes OUT/survey.bag (or OUT/survey/, OUT/survey.mcap) and beside it gt_trajectory.tum,
    gt_rig.yaml (true extrinsics; the log's /tf_static holds a perturbed guess), gt_scene.ply,
    gt_occupancy.pgm/.yaml and survey.json. Same seed, same data. Example:

        lasermap simulate -o survey --preset sample --format bag --seed 1

    A second walk of the same building for `lasermap localize`, its ground truth in the first
    survey's world frame (the frame of a map built from the first walk's ground truth):

        lasermap simulate -o walk2 --preset sample --scene-seed 1 --seed 2 --odometry-rate 50
    """
    import logging

    from lasermap_cli.errors import ConfigError
    from lasermap_cli.progress import progress_bar
    from lasermap_cli.report import stage_clock, update_report
    from lasermap_cli.simulate import LOG_FORMATS, preset_config, simulate_survey, write_survey
    from lasermap_cli.simulate.write import check_log_options, message_count

    logger = logging.getLogger(__name__)
    if fmt not in LOG_FORMATS:
        raise ConfigError(f"unknown --format '{fmt}' (known: {', '.join(LOG_FORMATS)})")
    if variant not in ("rotating", "actuated"):
        raise ConfigError(f"unknown --variant '{variant}' (known: rotating, actuated)")
    check_log_options(fmt, compression, storage)
    camera = None
    if depth_camera:
        try:
            width, height = (int(v) for v in depth_size.lower().split("x"))
        except ValueError as err:
            raise ConfigError(f"--depth-size takes WxH, e.g. 512x424, not {depth_size!r}") from err
        camera = {"width": width, "height": height, "rate": depth_rate}
    colour = None
    if rgb_camera:
        try:
            width, height = (int(v) for v in rgb_size.lower().split("x"))
        except ValueError as err:
            raise ConfigError(f"--rgb-size takes WxH, e.g. 192x108, not {rgb_size!r}") from err
        colour = {"width": width, "height": height, "rate": rgb_rate, "encoding": rgb_encoding}
    config = preset_config(
        preset,
        seed=seed,
        duration=duration,
        people=people,
        variant=variant,
        route=route,
        scene_seed=scene_seed,
        scene_route=scene_route,
        odometry_rate=odometry_rate,
        profiler_tilt_deg=_pair(profiler_tilt, "--profiler-tilt"),
        scanner_clock_offset=scanner_clock_offset,
        depth_camera=camera,
        hard_cases=hard_cases or None,
        rgb_camera=colour,
    )
    with stage_clock() as clock:
        rate_3d = config.scanner_slice_rate if variant == "rotating" else config.actuated_rate
        expected = int(config.duration * (config.profiler_rate + rate_3d))
        with progress_bar("simulating", expected, "messages") as advance:
            survey = simulate_survey(config, progress=advance)
        with progress_bar("writing", message_count(survey), "messages") as advance:
            log = write_survey(
                survey, out, fmt, compression=compression, storage=storage, progress=advance
            )
    figures = {
        "preset": preset,
        "log": str(log),
        "format": fmt,
        **{k: v for k, v in survey.summary.items() if isinstance(v, (int, float, str))},
        **clock.figures(),
    }
    update_report(out, "simulate", figures)
    logger.info(
        "wrote %s: %d profiler scans, %d scanner slices (%d points) in %.1f s",
        log,
        survey.summary["profiler_scans"],
        survey.summary["scanner_slices"],
        survey.summary["scanner_points"],
        clock.wall_s,
    )


def _pair(text: str | None, option: str) -> tuple[float, float] | None:
    """``"a,b"`` as two floats (None stays None: the preset's value)."""
    from lasermap_cli.errors import ConfigError

    if text is None:
        return None
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"{option} takes two numbers as A,B (got '{text}')") from None
    return a, b
