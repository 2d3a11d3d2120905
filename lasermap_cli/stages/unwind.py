"""Stage unwind: every point of the 3D sensor into the map at its own time
(``cloud_unwound.laz``)."""

from __future__ import annotations

import logging
import time
from contextlib import nullcontext
from dataclasses import replace
from pathlib import Path

import numpy as np

from lasermap_cli.config.gating import GatingConfig
from lasermap_cli.config.unwind import UnwindConfig
from lasermap_cli.errors import StageError
from lasermap_cli.io.atomic import check_output_file
from lasermap_cli.io.clouds import CloudWriter, cloud_format
from lasermap_cli.io.logs import open_log
from lasermap_cli.io.scanner_stream import scanner_batches
from lasermap_cli.io.sensors import ResolvedScanner, SensorOptions, resolve_sensors
from lasermap_cli.io.trajectories import read_tum
from lasermap_cli.pipeline import ProgressFactory, Section, StageContext
from lasermap_cli.semirigid.gait import with_carrier_lean
from lasermap_cli.unwind import PoseGrid, UnwindStats, to_mount_frame, unwind_points

__all__ = ["run", "scanner_section", "unwind", "warn_unknown_axis"]

logger = logging.getLogger(__name__)


def run(ctx: StageContext) -> Section:
    """The pipeline's unwind stage (with the calibrated OUT/rig.yaml when configured so)."""
    assert isinstance(ctx.config, UnwindConfig)
    sensors = ctx.sensors
    if ctx.config.rig == "calibrated":
        sensors = replace(sensors, rig=ctx.path("rig.yaml"))
    return unwind(
        ctx.log,
        ctx.path("trajectory_2d.tum"),
        ctx.path("cloud_unwound.laz"),
        ctx.config,
        sensors,
        ctx.gating,
        progress=ctx.progress,
    )


def unwind(
    log: Path,
    trajectory: Path,
    out: Path,
    config: UnwindConfig,
    sensors: SensorOptions = SensorOptions(),
    gating: GatingConfig = GatingConfig(),
    *,
    progress: ProgressFactory | None = None,
) -> Section:
    """Unwind the log's 3D sensor along ``trajectory`` into the cloud file ``out``; returns the
    report section (its place is beside ``out``)."""
    cloud_format(out)  # fail on an unknown extension or an unusable path before reading
    check_output_file(out)
    traj = read_tum(trajectory)
    stats = UnwindStats()
    started = time.perf_counter()
    with open_log(log) as opened:
        resolved = resolve_sensors(opened, sensors, profiler=False)
        scanner = resolved.require_scanner()
        warn_unknown_axis(scanner)
        traj = with_carrier_lean(traj, resolved.rig().carrier_lean_deg)
        grid = PoseGrid.from_trajectory(traj, T_right=scanner.T_base_mount, dt=config.pose_grid_dt)
        bar = (
            progress("unwind", scanner.messages, "slices")
            if progress is not None
            else nullcontext(None)
        )
        with (
            bar as advance,
            CloudWriter(out, fields=config.fields, slice_extra=scanner.messages > 65536) as writer,
        ):
            for batch in scanner_batches(opened, scanner, gating.gating(), config.batch_points):
                stats.points_in += batch.points_in
                stats.dropped_range += batch.dropped_range
                stats.dropped_blind_sector += batch.dropped_blind_sector
                stats.slices += batch.slices
                xyz, covered = to_mount_frame(scanner, batch.xyz, batch.time)
                idx = np.flatnonzero(covered)
                cloud = unwind_points(
                    xyz[idx],
                    batch.time[idx],
                    batch.slice_index[idx],
                    grid,
                    None,
                    intensity=batch.intensity[idx],
                    beam_index=batch.beam[idx],
                )
                stats.dropped_outside_trajectory += len(batch) - len(cloud)
                stats.points_out += len(cloud)
                writer.write(cloud)
                if advance is not None:
                    advance(batch.slices)
            if stats.points_out == 0:
                raise StageError(
                    f"unwind: none of the {stats.points_in:,} points of {scanner.topic} lies "
                    f"within the trajectory's time span [{traj.start:.3f}, {traj.end:.3f}] s and "
                    "the range gates"
                )
    wall = time.perf_counter() - started
    return {
        "topic": scanner.topic,
        **scanner_section(scanner),
        "trajectory": str(trajectory),
        "trajectory_span_s": [traj.start, traj.end],
        **stats.as_dict(),
        "gating": gating.model_dump(mode="json"),
        "points_per_s": round(stats.points_in / max(wall, 1e-9), 1),
        "output": out.name,
    }


def warn_unknown_axis(scanner: ResolvedScanner) -> None:
    """Say so when an actuated lidar's motor axis came from neither the rig nor the tf."""
    if scanner.kind == "laserscan" and not scanner.axis_known:
        logger.warning(
            "the motor's axis of %s is in neither the rig file nor the log's tf: +x of %s is "
            "assumed (lasermap calibrate detects it and writes it into its rig file)",
            scanner.topic,
            scanner.mount.frame,
        )


def scanner_section(scanner: ResolvedScanner) -> Section:
    """What the report says of the resolved 3D sensor: its role, mount and motion."""
    section: Section = {
        "sensor": scanner.role,
        "mount": {
            "frame": scanner.mount.frame,
            "source": scanner.source,
            "translation": list(scanner.mount.translation),
            "rotation_rpy_deg": list(scanner.mount.rotation_rpy_deg),
            "time_offset": scanner.mount.time_offset,
        },
    }
    if scanner.motion is not None:
        section["motion"] = scanner.motion.describe()
    if scanner.notes:
        section["sensor_notes"] = list(scanner.notes)
    return section
