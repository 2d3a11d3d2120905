"""``lasermap slam2d``: the planar trajectory and 2D map of the horizontal profiler."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

if TYPE_CHECKING:
    from contextlib import AbstractContextManager

    from lasermap_cli.config.slam2d import Slam2dConfig
    from lasermap_cli.progress import ProgressCallback

_MAX_WARNINGS = 5  # weakly observed stretches warned about one by one (all are in the report)


def slam2d(
    log: Path = typer.Argument(
        ..., exists=True, help="ROS 1 .bag, ROS 2 bag folder or .mcap file."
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
    from lasermap_cli.progress import progress_bar

    cfg = load_config(Slam2dConfig, config)
    figures = run_stage(
        log,
        out,
        cfg,
        rig=rig,
        profiler_topic=profiler_topic,
        odometry_topic=odometry_topic,
        progress=progress_bar,
    )
    typer.echo(
        f"slam2d: {figures['scans']} scans, {figures['matched']} matched, "
        f"{figures['failed_count']} failed, {figures['loop_closures']} loop closures, "
        f"{figures['scans_per_s']:.0f} scans/s → {out}"
    )


def run_stage(
    log: Path,
    out: Path,
    cfg: Slam2dConfig,
    *,
    rig: Path | None = None,
    profiler_topic: str | None = None,
    odometry_topic: str | None = None,
    progress: Any = None,
) -> dict[str, Any]:
    """Read the log, run the SLAM, write the outputs and the report section; returns the figures.

    ``progress`` is a factory like `lasermap_cli.progress.progress_bar` (None: no bar). Also
    used by the pipeline's slam2d stage.
    """
    import logging
    import time
    from contextlib import nullcontext

    import numpy as np

    from lasermap_cli.errors import StageError
    from lasermap_cli.io.grids import OccupancyGrid, write_map_server, write_png_preview
    from lasermap_cli.io.logs import detect_topics, open_log
    from lasermap_cli.io.records import LaserScan
    from lasermap_cli.io.rig import read_rig
    from lasermap_cli.io.trajectories import write_tum
    from lasermap_cli.maps.occupancy import profiler_occupancy
    from lasermap_cli.report import stage_clock, update_report
    from lasermap_cli.slam2d.slam import Slam2dParams, run_slam2d
    from lasermap_cli.slam2d.trajectory import base_trajectory, profiler_start_pose

    logger = logging.getLogger("lasermap_cli.commands.slam2d")
    params = Slam2dParams(
        **{k: v for k, v in cfg.model_dump().items() if k in Slam2dParams.__dataclass_fields__}
    )
    rig_data = read_rig(rig) if rig is not None else None
    with stage_clock() as clock, open_log(log) as opened:
        if profiler_topic is None and rig_data is not None and "profiler" in rig_data.sensors:
            profiler_topic = rig_data.sensors["profiler"].topic
        topic = detect_topics(opened, profiler_topic=profiler_topic, require_scanner=False).profiler
        assert topic is not None
        total = opened.topics()[topic].count
        base_frame = rig_data.base_frame if rig_data is not None else "base_link"
        scans: list[LaserScan] = []

        def collect() -> Any:
            for scan in opened.scans(topic):
                scans.append(scan)
                yield scan

        bar: AbstractContextManager[ProgressCallback | None] = (
            progress("slam2d", total, "scans") if progress is not None else nullcontext(None)
        )
        first = next(iter(opened.scans(topic)), None)
        if first is None:
            raise StageError(f"{log}: topic {topic} holds no scans")
        T_base_profiler = _extrinsic(opened, rig_data, base_frame, first.frame_id, logger)
        odometry, odometry_source = None, None
        if cfg.use_odometry or odometry_topic is not None:
            odometry, odometry_source = log_odometry(
                opened, odometry_topic, base_frame, T_base_profiler
            )
        slam_start = time.perf_counter()
        with bar as advance:
            result = run_slam2d(
                collect(),
                params,
                initial_pose=profiler_start_pose(T_base_profiler),
                odometry=odometry,
                progress=advance,
            )
        slam_wall = time.perf_counter() - slam_start
        if odometry is not None and result.odometry_scans == 0:
            logger.warning(
                "slam2d: the odometry (%s) covers none of the scans' times; constant velocity used",
                odometry_source,
            )
        if not np.any([s.matched for s in result.status]):
            raise StageError(f"slam2d: no scan of {topic} could be matched")
        trajectory = base_trajectory(result.times, result.poses, T_base_profiler)
        out.mkdir(parents=True, exist_ok=True)
        write_tum(out / "trajectory_2d.tum", trajectory)
        # the same hit/miss ray casting as export-map's profiler maps (Amanatides–Woo)
        states, counts = profiler_occupancy(
            scans[:: cfg.map_scan_stride],
            trajectory,
            T_base_profiler,
            resolution=cfg.map_resolution,
            occupied_threshold=cfg.map_occupied_ratio,
            max_range=cfg.model_range,
        )
        grid = OccupancyGrid(states, counts.resolution, (*counts.origin, 0.0))
        write_map_server(out / "map_2d.yaml", grid)
        write_png_preview(
            out / "map_2d.png", grid, trajectory.translations[:, :2], title="slam2d: map and path"
        )
    failed = _failures(result.status)
    for run in failed:
        logger.warning(
            "slam2d: %d scan(s) not matched from %.3f to %.3f s: %s",
            run["scans"],
            run["start"],
            run["end"],
            run["reason"],
        )
    weak = _weak_stretches(result.status, cfg.weak_returns, cfg.weak_warning_s)
    first_time = result.status[0].time if result.status else 0.0
    for run in weak[:_MAX_WARNINGS]:
        logger.warning(
            "slam2d: weakly observed %.1f–%.1f s into the log (%d scans; ~%s returns hold the "
            "least observed direction, e.g. a corridor's axis): the position along it rests on "
            "the prediction%s",
            max(run["start"] - first_time, 0.0),
            run["end"] - first_time,
            run["scans"],
            "no" if run["weakest_returns"] is None else f"{run['weakest_returns']:.0f}",
            "" if odometry_source else "; wheel odometry would help (--odometry-topic)",
        )
    if len(weak) > _MAX_WARNINGS:
        logger.warning(
            "slam2d: %d more weakly observed stretches (report.json)", len(weak) - _MAX_WARNINGS
        )
    matched = int(sum(s.matched for s in result.status))
    figures = clock.figures()
    content: dict[str, Any] = {
        "topic": topic,
        "scans": len(result.status),
        "matched": matched,
        "failed_count": len(result.status) - matched,
        "failed": failed,
        "degenerate_scans": int(sum(s.degenerate > 0 for s in result.status)),
        "weakly_observed": weak,
        "weakly_observed_s": round(sum(r["end"] - r["start"] for r in weak), 3),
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
        **figures,
        "outputs": ["trajectory_2d.tum", "map_2d.pgm", "map_2d.yaml", "map_2d.png"],
    }
    update_report(out, "slam2d", content)
    return content


def _extrinsic(opened: Any, rig: Any, base_frame: str, frame: str, logger: Any) -> Any:
    """T_base_profiler: the rig file's, else the log's tf, else identity (profiler = base)."""
    import numpy as np

    if rig is not None and "profiler" in rig.sensors:
        return rig.sensors["profiler"].T_base_sensor
    T = opened.extrinsic(base_frame, frame)
    if T is not None:
        return T
    logger.warning(
        "slam2d: no transform %s → %s in the log and no rig file; the profiler frame is the base",
        base_frame,
        frame or "?",
    )
    return np.eye(4)


def log_odometry(
    opened: Any, topic: str | None, base_frame: str, T_base_profiler: Any
) -> tuple[Any, str | None]:
    """The odometry prior of the open log as (`ProfilerOdometry`, source name): ``topic``
    (nav_msgs/Odometry), else the log's only Odometry topic, else a dynamic /tf chain
    ``odom`` → ``base_frame`` (REP 105 frame names; sampled at 50 Hz); (None, None) when the
    log has none."""
    import logging

    import numpy as np

    from lasermap_cli.errors import StageError
    from lasermap_cli.io.logs import ODOMETRY
    from lasermap_cli.slam2d.odometry import profiler_odometry

    if topic is None:
        topics = opened.topics_of_type(ODOMETRY)
        if len(topics) > 1:
            logging.getLogger(__name__).warning(
                "slam2d: several odometry topics (%s): none used; pick one with --odometry-topic",
                ", ".join(topics),
            )
            return None, None
        topic = topics[0] if topics else None
    if topic is not None:
        opened.topic(topic, ODOMETRY)
        samples = list(opened.odometry(topic))
        if len(samples) < 2:
            raise StageError(f"slam2d: odometry topic {topic} holds {len(samples)} message(s)")
        child = samples[0].child_frame or base_frame
        T_base_profiler = np.asarray(T_base_profiler)
        if child != base_frame:
            # odometry of another body frame: move it to base_link with the static tf
            tf = opened.tf()
            if not tf.can_transform(child, base_frame):
                raise StageError(
                    f"slam2d: odometry {topic} is of frame {child!r}, which tf does not link "
                    f"to {base_frame!r}"
                )
            T_base_profiler = tf.lookup(child, base_frame, samples[0].stamp) @ T_base_profiler
        return profiler_odometry(samples, T_base_profiler), topic
    tf = opened.tf()
    edge = next((v for (parent, _), v in tf.dynamic_edges().items() if parent == "odom"), None)
    if edge is None or not tf.can_transform("odom", base_frame) or tf.is_static("odom", base_frame):
        return None, None
    times = np.arange(edge[1], edge[2], 0.02)
    if len(times) < 2:
        return None, None
    T = tf.lookup_many("odom", base_frame, times)
    return profiler_odometry((times, T), T_base_profiler), f"/tf odom → {base_frame}"


def _runs(status: list[Any], member: Any) -> list[list[Any]]:
    """Maximal runs of consecutive scans for which ``member(scan)`` holds."""
    runs: list[list[Any]] = []
    previous = False
    for s in status:
        inside = bool(member(s))
        if inside and previous:
            runs[-1].append(s)
        elif inside:
            runs.append([s])
        previous = inside
    return runs


def _weak_stretches(
    status: list[Any], min_returns: float, min_duration: float
) -> list[dict[str, Any]]:
    """Runs of consecutive scans, at least ``min_duration`` s long, whose registration held the
    least observed direction with fewer than ``min_returns`` (unregistered scans count as weak):
    start/end time, count and the smallest figure of the run."""
    out: list[dict[str, Any]] = []
    for run in _runs(status, lambda s: not (s.weakest_returns >= min_returns)):  # NaN: weak
        if run[-1].time - run[0].time < min_duration:
            continue
        finite = [s.weakest_returns for s in run if math.isfinite(s.weakest_returns)]
        out.append(
            {
                "start": round(run[0].time, 6),
                "end": round(run[-1].time, 6),
                "scans": len(run),
                "weakest_returns": round(min(finite), 1) if finite else None,
            }
        )
    return out


def _failures(status: list[Any]) -> list[dict[str, Any]]:
    """Runs of consecutive unmatched scans: start/end time, count and the first reason."""
    return [
        {
            "start": round(run[0].time, 6),
            "end": round(run[-1].time, 6),
            "scans": len(run),
            "reason": run[0].reason,
        }
        for run in _runs(status, lambda s: not s.matched)
    ]
