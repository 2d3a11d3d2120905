"""Stage slam2d: the planar trajectory and the profiler's map (``trajectory_2d.tum``,
``map_2d.pgm/.yaml/.png``) from the horizontal profiler."""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Iterator
from contextlib import nullcontext
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.config.base import params_from
from lasermap_cli.config.slam2d import Slam2dConfig
from lasermap_cli.errors import StageError
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.atomic import check_output_dir, staged_outputs
from lasermap_cli.io.grids import OccupancyGrid, write_map_server, write_png_preview
from lasermap_cli.io.logs import open_log
from lasermap_cli.io.ordering import StampOrder, in_stamp_order
from lasermap_cli.io.records import LaserScan
from lasermap_cli.io.sensors import SensorOptions, resolve_odometry, resolve_sensors
from lasermap_cli.io.trajectories import write_tum
from lasermap_cli.maps.occupancy import profiler_occupancy
from lasermap_cli.pipeline import ProgressFactory, Section, StageContext
from lasermap_cli.slam2d.odometry import ProfilerOdometry, profiler_odometry
from lasermap_cli.slam2d.slam import Slam2dParams, Slam2dResult, run_slam2d
from lasermap_cli.slam2d.status import failed_stretches, weak_stretches
from lasermap_cli.slam2d.trajectory import base_trajectory, profiler_start_pose

__all__ = ["OUTPUTS", "run", "slam2d"]

logger = logging.getLogger(__name__)

OUTPUTS = ("trajectory_2d.tum", "map_2d.pgm", "map_2d.yaml", "map_2d.png")
_MAX_WARNINGS = 5  # weakly observed stretches warned about one by one (all are in the report)


def run(ctx: StageContext) -> Section:
    """The pipeline's slam2d stage."""
    assert isinstance(ctx.config, Slam2dConfig)
    return slam2d(ctx.log, ctx.out_dir, ctx.config, ctx.sensors, progress=ctx.progress)


def slam2d(
    log: Path,
    out: Path,
    config: Slam2dConfig,
    sensors: SensorOptions = SensorOptions(),
    *,
    progress: ProgressFactory | None = None,
) -> Section:
    """Read the profiler's scans, track them, write the trajectory and the map into ``out``;
    returns the report section."""
    check_output_dir(out)
    order = StampOrder()
    with open_log(log) as opened:
        resolved = resolve_sensors(opened, sensors, scanner=False)
        profiler = resolved.require_profiler()
        if profiler.messages == 0:
            raise StageError(f"{log}: topic {profiler.topic} holds no scans")
        T_base_profiler = profiler.mount.T_base_sensor
        offset = profiler.mount.time_offset
        scans: list[LaserScan] = []
        with_returns = 0

        def collect() -> Iterator[LaserScan]:
            nonlocal with_returns
            stream = in_stamp_order(opened.scans(profiler.topic), _stamp, order)
            for scan in stream:
                if offset:
                    scan = dataclasses.replace(scan, stamp=scan.stamp + offset)
                with_returns += bool(np.any(scan.valid))
                scans.append(scan)
                yield scan

        odometry, odometry_source = None, None
        if config.use_odometry or config.odometry_topic is not None:
            found = resolve_odometry(opened, config.odometry_topic, resolved.base_frame)
            if found is not None:
                odometry = profiler_odometry(
                    (found.times, found.T_odom_body), found.T_body_base @ T_base_profiler
                )
                odometry_source = found.source
        bar = (
            progress("slam2d", profiler.messages, "scans")
            if progress is not None
            else nullcontext(None)
        )
        slam_start = time.perf_counter()
        with bar as advance:
            result = run_slam2d(
                collect(),
                params_from(config, Slam2dParams),
                initial_pose=profiler_start_pose(T_base_profiler),
                odometry=odometry,
                progress=advance,
            )
        slam_wall = time.perf_counter() - slam_start
    if with_returns == 0:
        raise StageError(
            f"slam2d: none of the {order.messages} scans of {profiler.topic} has a valid return "
            "(every range NaN, inf, or outside [range_min, range_max]): nothing to map"
        )
    if (said := order.describe("scans")) is not None:
        logger.warning("slam2d: %s: %s", profiler.topic, said)
    _check(result, odometry, odometry_source, profiler.topic)
    if result.verdict:  # a track lost: a wrong trajectory is worse than none
        if not config.allow_partial:
            raise StageError(
                f"{result.verdict} (set slam2d allow_partial: true, or --allow-partial, to keep it)"
            )
        logger.warning("%s; kept (allow_partial)", result.verdict)
    trajectory = base_trajectory(result.times, result.poses, T_base_profiler)
    with staged_outputs(out) as stage:
        _write_outputs(stage, scans, trajectory, T_base_profiler, config)
    section = _section(result, config, profiler.topic, odometry_source, slam_wall)
    return {**section, "stamps": order.as_dict(), "scans_with_returns": with_returns}


def _stamp(scan: LaserScan) -> float:
    return scan.stamp


def _write_outputs(
    out: Path,
    scans: list[LaserScan],
    trajectory: Trajectory,
    T_base_profiler: NDArray[np.float64],
    config: Slam2dConfig,
) -> None:
    write_tum(out / "trajectory_2d.tum", trajectory)
    # the same hit/miss ray casting as export-map's profiler maps (Amanatides–Woo)
    states, counts = profiler_occupancy(
        scans[:: config.map_scan_stride],
        trajectory,
        T_base_profiler,
        resolution=config.map_resolution,
        occupied_threshold=config.map_occupied_ratio,
        no_return_free=config.map_no_return_free,
        max_range=config.model_range,
    )
    grid = OccupancyGrid(states, counts.resolution, (*counts.origin, 0.0))
    write_map_server(out / "map_2d.yaml", grid)
    write_png_preview(
        out / "map_2d.png", grid, trajectory.translations[:, :2], title="slam2d: map and path"
    )


def _check(
    result: Slam2dResult, odometry: ProfilerOdometry | None, source: str | None, topic: str
) -> None:
    if odometry is not None and result.odometry_scans == 0:
        logger.warning(
            "slam2d: the odometry (%s) covers none of the scans' times; constant velocity used",
            source,
        )
    if not np.any([s.matched for s in result.status]):
        raise StageError(f"slam2d: no scan of {topic} could be matched")


def _section(
    result: Slam2dResult,
    config: Slam2dConfig,
    topic: str,
    odometry_source: str | None,
    slam_wall: float,
) -> Section:
    """The report section, after warning about every unmatched and (the first few) weakly
    observed stretches."""
    failed = failed_stretches(result.status)
    for stretch in failed:
        logger.warning(
            "slam2d: %d scan(s) not matched from %.3f to %.3f s: %s",
            stretch.scans,
            stretch.start,
            stretch.end,
            stretch.reason,
        )
    weak = weak_stretches(result.status, config.weak_returns, config.weak_warning_s)
    first_time = result.status[0].time if result.status else 0.0
    for stretch in weak[:_MAX_WARNINGS]:
        returns = stretch.weakest_returns
        logger.warning(
            "slam2d: weakly observed %.1f–%.1f s into the log (%d scans; ~%s returns hold the "
            "least observed direction, e.g. a corridor's axis): the position along it rests on "
            "the prediction%s",
            max(stretch.start - first_time, 0.0),
            stretch.end - first_time,
            stretch.scans,
            "no" if returns is None else f"{returns:.0f}",
            "" if odometry_source else "; wheel odometry would help (--odometry-topic)",
        )
    if len(weak) > _MAX_WARNINGS:
        logger.warning(
            "slam2d: %d more weakly observed stretches (report.json)", len(weak) - _MAX_WARNINGS
        )
    matched = int(sum(s.matched for s in result.status))
    return {
        "verdict": result.verdict or "ok",
        "unmatched_share": round(result.unmatched_share, 4),
        "lost_track": result.lost_track,
        "restarts": result.restarts,
        "unmatched_stretches": [u.to_dict() for u in result.unmatched_stretches],
        "topic": topic,
        "scans": len(result.status),
        "matched": matched,
        "failed_count": len(result.status) - matched,
        "failed": [f.failed_dict() for f in failed],
        "degenerate_scans": int(sum(s.degenerate > 0 for s in result.status)),
        "weakly_observed": [w.weak_dict() for w in weak],
        "weakly_observed_s": round(sum(w.duration for w in weak), 3),
        "ransac_runs": result.ransac_runs,
        "odometry": {"source": odometry_source, "scans": result.odometry_scans},
        "submaps": len(result.submap_poses),
        "loop_candidates": result.loop_candidates,
        "loop_closures": len(result.loops),
        "loops": [
            {"old": lc.old, "new": lc.new, "inlier_ratio": round(lc.inlier_ratio, 3)}
            for lc in result.loops
        ],
        "loop_correction_end_m": round(
            float(np.hypot(*(result.poses[-1, :2] - result.poses_odometry[-1, :2]))), 4
        ),
        # tracking incl. reading the scans (the stage's wall_s adds the map, PNG and I/O)
        "slam_wall_s": round(slam_wall, 3),
        "scans_per_s": round(len(result.status) / max(slam_wall, 1e-9), 1),
        "outputs": list(OUTPUTS),
    }
