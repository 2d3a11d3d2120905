"""`lasermap localize`: a second log localised in a surfel map (files in, trajectory out).

Reads the surfel map (a PLY, or OUT/surfels.ply of a survey folder), the log's sensors (the
rig file's mounts when given, else the log's /tf_static), the motion (wheel odometry when the
log has it, else the profiler tracked scan to scan by slam2d), turns the scanner's slices or
the profiler's scans into `Observation`s in base_link (each point moved to the update's time
by the motion), runs `localize.localize` and writes OUT/trajectory_localized.tum and the
``localize`` section of OUT/report.json. Inputs and the output folder are checked first.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from lasermap_cli.errors import InputError, StageError
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.atomic import check_output_dir, staged_outputs
from lasermap_cli.io.logs import open_log
from lasermap_cli.io.records import LaserScan, PointSlice
from lasermap_cli.io.sensors import SensorOptions, resolve_odometry, resolve_sensors
from lasermap_cli.io.surfels import read_surfels
from lasermap_cli.io.trajectories import read_tum, write_tum
from lasermap_cli.localize import (
    LocalizationResult,
    MclParams,
    Observation,
    localization_map,
    localize,
)
from lasermap_cli.report import update_report
from lasermap_cli.slam2d import Slam2dParams, run_slam2d
from lasermap_cli.slam2d.trajectory import base_trajectory, profiler_start_pose
from lasermap_cli.surfels import SurfelMap

__all__ = [
    "TRAJECTORY_NAME",
    "PlanarTrack",
    "localize_log",
    "observations_2d",
    "observations_3d",
    "read_map",
    "slam2d_track",
    "track_from_matrices",
]

logger = logging.getLogger(__name__)

TRAJECTORY_NAME = "trajectory_localized.tum"
SURFELS_NAME = "surfels.ply"
MIN_RANGE = 0.3  # m: closer returns hit the rig or its carrier
F64 = NDArray[np.float64]


@dataclass(frozen=True)
class PlanarTrack:
    """base_link's planar pose (x, y, unwrapped yaw) in the odometry frame over time."""

    times: F64
    poses: F64

    def at(self, times: F64) -> F64:
        """(N, 3) poses at ``times`` (linear; clamped to the ends)."""
        t = np.asarray(times, np.float64)
        return np.column_stack([np.interp(t, self.times, self.poses[:, k]) for k in range(3)])


def track_from_matrices(times: F64, T_odom_base: F64) -> PlanarTrack:
    """The planar track of (N, 4, 4) base_link poses (roll, pitch and z dropped)."""
    yaw = np.unwrap(np.arctan2(T_odom_base[:, 1, 0], T_odom_base[:, 0, 0]))
    order = np.argsort(times, kind="stable")
    poses = np.column_stack([T_odom_base[:, 0, 3], T_odom_base[:, 1, 3], yaw])[order]
    return PlanarTrack(np.asarray(times, np.float64)[order], poses)


def _move(points: F64, rel: F64) -> F64:
    """Points (N, 3) moved by per-point planar poses (N, 3)."""
    c, s = np.cos(rel[:, 2]), np.sin(rel[:, 2])
    x = rel[:, 0] + c * points[:, 0] - s * points[:, 1]
    y = rel[:, 1] + s * points[:, 0] + c * points[:, 1]
    return np.column_stack([x, y, points[:, 2]])


def observations_3d(
    slices: Iterable[PointSlice],
    track: PlanarTrack,
    T_base_scanner: F64,
    period: float,
    *,
    window: float | None = None,
    time_offset: float = 0.0,
) -> Iterator[Observation]:
    """One observation every ``period`` s of scanner time holding the slices of the last
    ``window`` s (default: the period, each slice used once), every point moved to base_link
    at the update's time by the track.

    A line scanner sees one narrow azimuth per slice (the simulated head turns about 90°/s), so
    an update needs the last second of slices to constrain x, y and yaw at once; the track
    (odometry) carries the older points along, which costs its drift over the window only."""
    R, t = T_base_scanner[:3, :3], T_base_scanner[:3, 3]
    span = period if window is None else window
    recent: deque[tuple[float, F64]] = deque()  # (stamp, points in the odometry frame)
    last: float | None = None
    for piece in slices:
        if len(piece) == 0:
            continue
        keep = np.einsum("ij,ij->i", piece.xyz, piece.xyz) >= MIN_RANGE**2
        stamp = float(piece.stamp + time_offset)
        pose = track.at(piece.time[keep] + time_offset)
        recent.append((stamp, _move(piece.xyz[keep] @ R.T + t, pose)))
        while recent and recent[0][0] <= stamp - span:
            recent.popleft()
        if last is None:
            last = stamp
        if stamp - last >= period - 1e-9:
            last = stamp
            ref = track.at(np.array([stamp]))[0]
            points = np.concatenate([p for _, p in recent])
            yield Observation(time=stamp, odometry=ref, points=_into(points, ref))


def _into(points_odom: F64, ref: F64) -> F64:
    """Points (N, 3) of the odometry frame in base_link at planar pose ``ref``."""
    c, s = math.cos(ref[2]), math.sin(ref[2])
    dx, dy = points_odom[:, 0] - ref[0], points_odom[:, 1] - ref[1]
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy, points_odom[:, 2]])


def scan_endpoints(
    scan: LaserScan, T_base_profiler: F64, track: PlanarTrack | None = None
) -> tuple[F64, float]:
    """(M, 3) end points of the scan's valid beams in base_link and their time: the scan's mid
    time. With ``track`` each beam is moved to base_link at that time from its own (a 25 Hz
    scan lasts 40 ms, in which the carrier walks 5 cm)."""
    r = scan.ranges.astype(np.float64)
    index = np.arange(len(r))
    angles = scan.angle_min + scan.angle_increment * index
    ok = np.isfinite(r) & (r >= max(scan.range_min, MIN_RANGE)) & (r <= scan.range_max)
    local = np.column_stack(
        [r[ok] * np.cos(angles[ok]), r[ok] * np.sin(angles[ok]), np.zeros(int(ok.sum()))]
    )
    points = local @ T_base_profiler[:3, :3].T + T_base_profiler[:3, 3]
    t_mid = float(scan.stamp + scan.time_increment * (len(r) - 1) / 2.0)
    if track is None or scan.time_increment == 0:
        return points, t_mid
    times = scan.stamp + scan.time_increment * index[ok]
    ref = track.at(np.array([t_mid]))[0]
    return _into(_move(points, track.at(times)), ref), t_mid


def observations_2d(
    scans: Iterable[LaserScan], track: PlanarTrack, T_base_profiler: F64, period: float
) -> Iterator[Observation]:
    """One profiler scan every ``period`` s as an observation: its end points in base_link at
    the scan's mid time, each beam moved there by the track."""
    last: float | None = None
    for scan in scans:
        if last is not None and scan.stamp - last < period - 1e-6:
            continue
        last = scan.stamp
        points, t_mid = scan_endpoints(scan, T_base_profiler, track)
        yield Observation(time=t_mid, odometry=track.at(np.array([t_mid]))[0], points=points)


def read_map(source: Path) -> tuple[SurfelMap, Path]:
    """The surfel map at ``source`` (a PLY, or a survey folder holding surfels.ply)."""
    path = source / SURFELS_NAME if source.is_dir() else source
    if not path.is_file():
        raise InputError(
            f"no surfel map at {path}"
            + (" (run `lasermap surfel-map` first)" if source.is_dir() else "")
        )
    return read_surfels(path), path


def default_base_z(source: Path) -> float:
    """base_link's height in the map frame: the median of the map survey's trajectory when
    ``source`` is a survey folder with one, else 0 (the map frame starts at base_link)."""
    for name in ("trajectory.tum", "trajectory_2d.tum"):
        if source.is_dir() and (source / name).is_file():
            return float(np.median(read_tum(source / name).translations[:, 2]))
    return 0.0


def localize_log(
    log: Path,
    map_source: Path,
    out: Path,
    *,
    model: str = "3d",
    start: tuple[float, float, float] | None = None,
    params: MclParams = MclParams(),
    rig: Path | None = None,
    base_z: float | None = None,
    odometry_topic: str | None = None,
    progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Localise ``log`` in the surfel map ``map_source``; writes OUT/trajectory_localized.tum
    and the report section (returned)."""
    if model not in ("3d", "2d"):
        raise InputError(f"unknown --model {model!r} (known: 3d, 2d)")
    surfels, map_path = read_map(map_source)
    check_output_dir(out)
    z = default_base_z(map_source) if base_z is None else base_z
    wall0 = time.perf_counter()
    with open_log(log) as opened:
        sensors = resolve_sensors(
            opened, SensorOptions(rig=rig), profiler="required", scanner=model == "3d"
        )
        profiler = sensors.require_profiler()
        T_base_profiler = profiler.mount.T_base_sensor
        try:
            lmap = localization_map(
                surfels, base_z=z, profiler_z=float(T_base_profiler[2, 3]), model=model
            )
        except ValueError as err:
            raise InputError(f"{map_path}: {err}") from err
        scans = [
            dataclasses.replace(s, stamp=s.stamp + profiler.mount.time_offset)
            for s in opened.scans(profiler.topic)
        ]
        if not scans:
            raise StageError(f"{log}: topic {profiler.topic} holds no scans")
        found = resolve_odometry(opened, odometry_topic, sensors.base_frame)
        if found is not None:
            motion = f"wheel odometry ({found.source})"
            track = track_from_matrices(found.times, found.T_odom_body @ found.T_body_base)
        else:
            motion = "slam2d tracking of the profiler (no odometry in the log)"
            track = slam2d_track(scans, T_base_profiler)
        if model == "3d":
            scanner = sensors.require_scanner()
            if scanner.kind != "pointcloud2":
                raise InputError(
                    f"--model 3d reads a PointCloud2 scanner; {scanner.topic} is a LaserScan on "
                    "a motor (use --model 2d)"
                )
            observations: Iterable[Observation] = observations_3d(
                opened.slices(scanner.topic),
                track,
                scanner.T_base_mount,
                params.update_period,
                time_offset=scanner.time_offset,
            )
        else:
            observations = observations_2d(scans, track, T_base_profiler, params.update_period)
        try:
            result = localize(observations, lmap, params, start=start, progress=progress)
        except ValueError as err:
            raise InputError(f"{map_path}: {err}") from err
    wall = time.perf_counter() - wall0
    if len(result) == 0:
        raise StageError(f"{log}: no measurement to localise with")
    with staged_outputs(out) as stage:
        write_tum(stage / TRAJECTORY_NAME, localized_trajectory(result, z))
    section = report_section(result, model=model, params=params, motion=motion, wall_s=wall)
    section.update(map=str(map_path), log=str(log), base_z=z, start=_start(start))
    update_report(out, "localize", section)
    return section


def slam2d_track(scans: list[LaserScan], T_base_profiler: F64) -> PlanarTrack:
    """base_link's track from slam2d over the profiler's scans (a walking rig has no wheels)."""
    result = run_slam2d(
        iter(scans), Slam2dParams(), initial_pose=profiler_start_pose(T_base_profiler)
    )
    trajectory = base_trajectory(result.times, result.poses, T_base_profiler)
    return track_from_matrices(trajectory.times, trajectory.matrices())


def localized_trajectory(result: LocalizationResult, base_z: float) -> Trajectory:
    """The estimates as a level base_link trajectory at height ``base_z``."""
    rotations = Rotation.from_euler("z", result.poses[:, 2:3])
    translations = np.column_stack([result.poses[:, :2], np.full(len(result), base_z)])
    return Trajectory(result.times, rotations, translations)


def report_section(
    result: LocalizationResult, *, model: str, params: MclParams, motion: str, wall_s: float
) -> dict[str, Any]:
    """The figures of a run: per-update timing and spread, particles, real-time factor."""
    ms = result.update_ms
    duration = float(result.times[-1] - result.times[0]) if len(result) > 1 else 0.0
    return {
        "model": model,
        "motion": motion,
        "updates": len(result),
        "particles": {
            "tracking": params.particles,
            "global": params.global_particles,
            "first": int(result.particles[0]),
            "last": int(result.particles[-1]),
            "recoveries": result.recoveries,
        },
        "update_ms": {
            "mean": float(ms.mean()),
            "median": float(np.median(ms)),
            "p95": float(np.percentile(ms, 95)),
            "max": float(ms.max()),
        },
        "spread_m": {
            "median": float(np.median(result.spread)),
            "last": float(result.spread[-1]),
            "max": float(result.spread.max()),
        },
        "yaw_spread_deg": {
            "median": math.degrees(float(np.median(result.yaw_spread))),
            "last": math.degrees(float(result.yaw_spread[-1])),
        },
        "per_update": {
            "time": result.times.tolist(),
            "ms": ms.round(3).tolist(),
            "spread_m": result.spread.round(4).tolist(),
        },
        "log_duration_s": duration,
        "wall_s": wall_s,
        "real_time_factor": duration / wall_s if wall_s > 0 else 0.0,
    }


def _start(start: tuple[float, float, float] | None) -> Any:
    if start is None:
        return "global"
    return {"x": start[0], "y": start[1], "yaw_deg": math.degrees(start[2])}
