"""``lasermap unwind``: every point of the 3D sensor into the map frame at its own time."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from lasermap_cli.config.unwind import UnwindConfig
    from lasermap_cli.io.logs import Log
    from lasermap_cli.io.rig import Rig, SensorMount
    from lasermap_cli.unwind import Gating, JointTrack, UnwindStats


def unwind(
    log: Path = typer.Argument(
        ..., exists=True, help="ROS 1 .bag, ROS 2 bag folder or .mcap file."
    ),
    trajectory: Path = typer.Option(
        ...,
        "--trajectory",
        "-t",
        exists=True,
        dir_okay=False,
        help="TUM trajectory of base_link in map (e.g. OUT/trajectory_2d.tum).",
    ),
    out: Path = typer.Option(
        ...,
        "--out",
        "-o",
        dir_okay=False,
        help="Cloud to write: .laz, .las, .ply, .pcd or .e57 (report.json goes beside it).",
    ),
    rig: Path | None = typer.Option(
        None,
        "--rig",
        exists=True,
        dir_okay=False,
        help="Rig YAML; its 'scanner' (or 'actuated') mount replaces the log's /tf_static.",
    ),
    scanner_topic: str | None = typer.Option(
        None, help="PointCloud2 (or actuated LaserScan) topic of the 3D sensor (default: detected)."
    ),
    config: Path | None = typer.Option(
        None,
        "--config",
        exists=True,
        dir_okay=False,
        help="YAML overriding the defaults of configs/unwind.yaml.",
    ),
    min_range: float | None = typer.Option(None, help="Override min_range, m."),
    max_range: float | None = typer.Option(None, help="Override max_range, m."),
) -> None:
    """Unwind the rotating scanner (or actuated lidar): each point goes to the map with
    T_map_base(t)·T_base_scanner·p at its own time t (trajectory Slerp + linear), after range
    gating and the carrier's blind sector; points outside the trajectory's time span are dropped
    and counted. Streams in batches (bounded memory) and writes the cloud with time, intensity,
    slice and beam per point, plus the "unwind" section of report.json beside it.

    Example:

        lasermap unwind survey/survey.bag -t out/trajectory_2d.tum -o out/cloud_unwound.laz
    """
    from lasermap_cli.config.base import load_config
    from lasermap_cli.config.unwind import UnwindConfig
    from lasermap_cli.progress import progress_bar

    cfg = load_config(UnwindConfig, config, min_range=min_range, max_range=max_range)
    figures = run_stage(
        log, trajectory, out, cfg, rig=rig, scanner_topic=scanner_topic, progress=progress_bar
    )
    typer.echo(
        f"unwind: {figures['points_out']:,} of {figures['points_in']:,} points "
        f"({figures['dropped_outside_trajectory']:,} outside the trajectory, "
        f"{figures['dropped_range']:,} by range, {figures['dropped_blind_sector']:,} in the blind "
        f"sector), {figures['points_per_s']:,.0f} points/s → {out}"
    )


# ------------------------------------------------------------------------ the sensor's data


@dataclass
class SensorSource:
    """The 3D sensor of a log, read as batches of points in its *mount* frame.

    The rotating scanner's mount frame is its own (non-rotating) frame; the actuated lidar's is
    the actuator base (``tilt_base``): its points are turned by the joint angle at their time,
    ``Rot_axis(angle(t))·T_axis_laser·p``. Times include the mount's ``time_offset``.
    """

    log: Log
    topic: str
    kind: str  # "pointcloud2" | "laserscan"
    role: str  # rig role: "scanner" | "actuated"
    mount: SensorMount
    base_frame: str
    messages: int
    joint: JointTrack | None = None
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    T_axis_laser: NDArray[np.float64] | None = None
    extra_drop: int = field(default=0)

    @property
    def T_base_mount(self) -> NDArray[np.float64]:
        return self.mount.T_base_sensor

    def batches(
        self, gating: Gating, batch_points: int, stats: UnwindStats
    ) -> Iterator[
        tuple[
            NDArray[np.float64],
            NDArray[np.float64],
            NDArray[np.int64],
            NDArray[np.float32],
            NDArray[np.int32],
        ]
    ]:
        """(xyz in the mount frame, times, slice index, intensity, beam) per batch, gated;
        ``stats`` counts the input, the gated points and the slices."""
        import numpy as np

        from lasermap_cli.unwind import gate_mask, rotate_about_axis

        offset = np.float64(self.mount.time_offset)
        if self.kind == "pointcloud2":
            for batch in self.log.slice_batches(self.topic, max_points=batch_points):
                keep, d_range, d_blind = gate_mask(batch.xyz, gating)
                stats.points_in += len(batch)
                stats.dropped_range += d_range
                stats.dropped_blind_sector += d_blind
                stats.slices += len(batch.slice_stamps)
                idx = np.flatnonzero(keep)
                yield (
                    batch.xyz[idx],
                    batch.time[idx] + offset,
                    batch.slice_index[idx],
                    batch.intensity[idx],
                    batch.ring[idx],
                )
            return
        assert self.joint is not None
        joint = self.joint
        T = np.eye(4) if self.T_axis_laser is None else self.T_axis_laser
        parts: list[tuple[Any, ...]] = []
        pending = 0

        def flush() -> tuple[Any, ...]:
            nonlocal pending
            xyz = np.concatenate([p[0] for p in parts])
            times = np.concatenate([p[1] for p in parts]) + offset
            slice_index = np.concatenate([p[2] for p in parts])
            intensity = np.concatenate([p[3] for p in parts])
            beams = np.concatenate([p[4] for p in parts])
            parts.clear()
            pending = 0
            keep, d_range, d_blind = gate_mask(xyz, gating)
            inside = (times >= joint.start) & (times <= joint.end)
            stats.points_in += len(xyz)
            stats.dropped_range += d_range
            stats.dropped_blind_sector += d_blind
            stats.dropped_outside_trajectory += int(np.count_nonzero(keep & ~inside))
            idx = np.flatnonzero(keep & inside)
            p_axis = xyz[idx] @ T[:3, :3].T + T[:3, 3]
            p_mount = rotate_about_axis(p_axis, np.asarray(self.axis), joint.at(times[idx]))
            return p_mount, times[idx], slice_index[idx], intensity[idx], beams[idx]

        for index, scan in enumerate(self.log.scans(self.topic)):
            ok = scan.valid
            r = scan.ranges[ok].astype(np.float64)
            a = scan.angles[ok]
            xyz = np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros(len(r))])
            inten = (
                scan.intensities[ok].astype(np.float32)
                if len(scan.intensities) == len(scan.ranges)
                else np.zeros(len(r), np.float32)
            )
            beams = np.flatnonzero(ok).astype(np.int32)
            parts.append((xyz, scan.beam_times[ok], np.full(len(r), index, np.int64), inten, beams))
            stats.slices += 1
            pending += len(r)
            if pending >= batch_points:
                yield flush()
        if parts:
            yield flush()


def open_sensor(opened: Log, rig_data: Rig | None, scanner_topic: str | None) -> SensorSource:
    """Find the 3D sensor's topic, kind and prior mount (rig file, else the log's tf)."""
    import numpy as np

    from lasermap_cli.errors import StageError
    from lasermap_cli.io.logs import detect_topics
    from lasermap_cli.io.rig import SensorMount
    from lasermap_cli.unwind import JointTrack

    role_mount = None
    if rig_data is not None:
        for role in ("scanner", "actuated"):
            if role in rig_data.sensors:
                role_mount = (role, rig_data.sensors[role])
                break
    if scanner_topic is None and role_mount is not None:
        scanner_topic = role_mount[1].topic
    detected = detect_topics(opened, scanner_topic=scanner_topic, require_profiler=False)
    topic, kind = detected.scanner, detected.scanner_kind
    assert topic is not None and kind is not None
    base_frame = rig_data.base_frame if rig_data is not None else "base_link"
    sensor_frame = detected.frames.get(topic, "")
    role = "scanner" if kind == "pointcloud2" else "actuated"
    messages = opened.topics()[topic].count
    if role_mount is not None:
        role, mount = role_mount
    else:
        tf = opened.tf()
        frame = sensor_frame
        if kind == "laserscan":  # the actuator's base: the laser frame's parent in tf
            parents = [p for (p, c) in tf.dynamic_edges() if c == sensor_frame]
            if not parents:
                raise StageError(
                    f"{opened.path.name}: no /tf motor transform for the actuated frame "
                    f"'{sensor_frame}'; pass --rig with an 'actuated' sensor"
                )
            frame = parents[0]
        T = opened.extrinsic(base_frame, frame)
        if T is None:
            raise StageError(
                f"{opened.path.name}: no transform {base_frame} → {frame or '?'} in the log; "
                "pass --rig with the sensor's extrinsic"
            )
        extra: dict[str, Any] = {}
        if kind == "laserscan":
            extra = {"laser_frame": sensor_frame, "joint": "tilt_joint"}
        mount = SensorMount.from_matrix(frame, T, topic=topic, extra=extra)
    source = SensorSource(opened, topic, kind, role, mount, base_frame, messages)
    if kind == "laserscan":
        joint_topic = str(mount.extra.get("joint_topic", "/joint_states"))
        joint_name = str(mount.extra.get("joint", "tilt_joint"))
        axis = np.asarray(mount.extra.get("joint_axis", [1.0, 0.0, 0.0]), dtype=np.float64)
        source.joint = JointTrack.from_samples(opened.joint_states(joint_topic), joint_name)
        source.axis = (float(axis[0]), float(axis[1]), float(axis[2]))
        if "laser_translation" in mount.extra or "laser_rotation_rpy_deg" in mount.extra:
            from lasermap_cli.geometry.se3 import from_rotation_translation, rpy_deg_to_rotation

            source.T_axis_laser = from_rotation_translation(
                rpy_deg_to_rotation(mount.extra.get("laser_rotation_rpy_deg", [0, 0, 0])),
                mount.extra.get("laser_translation", [0, 0, 0]),
            )
    return source


def gating_of(cfg: Any) -> Gating:
    """`Gating` from a config with min_range, max_range and blind_sectors_deg."""
    from lasermap_cli.unwind import Gating

    return Gating(
        min_range=cfg.min_range,
        max_range=cfg.max_range,
        blind_sectors_deg=tuple((float(a), float(b)) for a, b in cfg.blind_sectors_deg),
    )


# ------------------------------------------------------------------------ the stage


def run_stage(
    log: Path,
    trajectory: Path,
    out: Path,
    cfg: UnwindConfig,
    *,
    rig: Path | None = None,
    scanner_topic: str | None = None,
    progress: Any = None,
) -> dict[str, Any]:
    """Unwind the log's 3D sensor along ``trajectory`` into the cloud file ``out`` and write the
    "unwind" section of report.json beside it; returns the figures. ``progress`` is a factory
    like `lasermap_cli.progress.progress_bar` (None: no bar). Also used by the pipeline."""
    from contextlib import nullcontext

    from lasermap_cli.cloud import Cloud
    from lasermap_cli.errors import StageError
    from lasermap_cli.io.clouds import CloudWriter, cloud_format
    from lasermap_cli.io.logs import open_log
    from lasermap_cli.io.rig import read_rig
    from lasermap_cli.io.trajectories import read_tum
    from lasermap_cli.report import stage_clock, update_report
    from lasermap_cli.unwind import PoseGrid, UnwindStats, unwind_points

    cloud_format(out)  # fail on an unknown extension before reading anything
    traj = read_tum(trajectory)
    rig_data = read_rig(rig) if rig is not None else None
    stats = UnwindStats()
    gating = gating_of(cfg)
    with stage_clock() as clock, open_log(log) as opened:
        source = open_sensor(opened, rig_data, scanner_topic)
        grid = PoseGrid.from_trajectory(traj, T_right=source.T_base_mount, dt=cfg.pose_grid_dt)
        bar: Any = (
            progress("unwind", source.messages, "slices")
            if progress is not None
            else nullcontext(None)
        )
        with (
            bar as advance,
            CloudWriter(out, fields=cfg.fields, slice_extra=source.messages > 65536) as writer,
        ):
            reported = 0
            for xyz, times, slice_index, intensity, beams in source.batches(
                gating, cfg.batch_points, stats
            ):
                cloud: Cloud = unwind_points(
                    xyz,
                    times,
                    slice_index,
                    grid,
                    None,
                    intensity=intensity,
                    beam_index=beams,
                )
                stats.dropped_outside_trajectory += len(xyz) - len(cloud)
                stats.points_out += len(cloud)
                writer.write(cloud)
                if advance is not None:
                    advance(stats.slices - reported)
                reported = stats.slices
            if stats.points_out == 0:
                raise StageError(
                    f"unwind: none of the {stats.points_in:,} points of {source.topic} lies within "
                    f"the trajectory's time span [{traj.start:.3f}, {traj.end:.3f}] s and the "
                    "range gates"
                )
    figures = clock.figures()
    content: dict[str, Any] = {
        "topic": source.topic,
        "sensor": source.role,
        "mount": {
            "frame": source.mount.frame,
            "translation": list(source.mount.translation),
            "rotation_rpy_deg": list(source.mount.rotation_rpy_deg),
            "time_offset": source.mount.time_offset,
        },
        "trajectory": str(trajectory),
        "trajectory_span_s": [traj.start, traj.end],
        **stats.as_dict(),
        "gating": {
            "min_range": cfg.min_range,
            "max_range": cfg.max_range,
            "blind_sectors_deg": [list(s) for s in cfg.blind_sectors_deg],
        },
        "points_per_s": round(stats.points_in / max(figures["wall_s"], 1e-9), 1),
        **figures,
        "output": out.name,
    }
    update_report(out.parent, "unwind", content)
    return content
