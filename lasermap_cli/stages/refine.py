"""Stage refine: semi-rigid SLAM, a 6-DoF pose per scanner slice until the cloud agrees with
itself (``trajectory.tum``, ``cloud.laz``, ``refine_top.png``, ``refine_section.png``)."""

from __future__ import annotations

import logging
from contextlib import nullcontext
from dataclasses import replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.config.base import params_from
from lasermap_cli.config.gating import GatingConfig
from lasermap_cli.config.refine import RefineConfig
from lasermap_cli.errors import StageError
from lasermap_cli.geometry.bounds import column_max, column_min
from lasermap_cli.geometry.gating import Gating, gate_mask
from lasermap_cli.geometry.se3 import invert
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.atomic import check_output_dir, staged_outputs
from lasermap_cli.io.clouds import CloudWriter
from lasermap_cli.io.logs import open_log
from lasermap_cli.io.records import PointSlice
from lasermap_cli.io.sensors import SensorOptions, resolve_sensors
from lasermap_cli.io.trajectories import read_tum, write_tum
from lasermap_cli.pipeline import ProgressFactory, Section, StageContext
from lasermap_cli.semirigid import IterationStats, RefineParams, refine_trajectory
from lasermap_cli.semirigid.gait import with_carrier_lean
from lasermap_cli.semirigid.semirigid import RefineResult
from lasermap_cli.unwind import unwind_slices

__all__ = ["OUTPUTS", "refine", "run"]

logger = logging.getLogger(__name__)

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]
OUTPUTS = ("trajectory.tum", "cloud.laz", "refine_top.png", "refine_section.png")


def run(ctx: StageContext) -> Section:
    """The pipeline's refine stage: from the calibrated OUT/rig.yaml when calibrate ran."""
    assert isinstance(ctx.config, RefineConfig)
    calibrated = ctx.path("rig.yaml")
    sensors = replace(ctx.sensors, rig=calibrated) if calibrated.is_file() else ctx.sensors
    return refine(
        ctx.log,
        ctx.path("trajectory_2d.tum"),
        ctx.out_dir,
        ctx.config,
        sensors,
        ctx.gating,
        progress=ctx.progress,
    )


class _Points:
    """The scanner's gated points in base_link with their times and slice (node) per point,
    one node per slice that holds at least three points within the input trajectory.

    Built in two passes over the slices (which points stay, then the arrays filled in place) so
    that no list of per-slice copies is held beside the whole arrays."""

    def __init__(
        self,
        slices: list[PointSlice],
        T_base_scanner: F64,
        offset: float,
        gating: Gating,
        span: tuple[float, float],
    ) -> None:
        kept: list[tuple[int, NDArray[np.bool_]]] = []  # (slice, its points that stay)
        node_times: list[float] = []
        for index, piece in enumerate(slices):
            keep, _, _ = gate_mask(piece.xyz, gating)
            times = piece.time + offset
            keep &= (times >= span[0]) & (times <= span[1])
            if np.count_nonzero(keep) < 3:
                continue
            times = times[keep]
            mid = 0.5 * (float(times.min()) + float(times.max()))
            if node_times and mid <= node_times[-1]:
                mid = node_times[-1] + 1e-6
            kept.append((index, keep))
            node_times.append(mid)
        if len(node_times) < 2:
            raise StageError("refine: fewer than two scanner slices lie within the trajectory")
        total = sum(int(np.count_nonzero(keep)) for _, keep in kept)
        self.points_base = np.empty((total, 3))
        self.times = np.empty(total)
        self.node_of_point = np.empty(total, np.int64)
        R, t = T_base_scanner[:3, :3], T_base_scanner[:3, 3]
        at = 0
        for node, (index, keep) in enumerate(kept):
            piece = slices[index]
            end = at + int(np.count_nonzero(keep))
            self.points_base[at:end] = piece.xyz[keep] @ R.T + t
            self.times[at:end] = piece.time[keep] + offset
            self.node_of_point[at:end] = node
            at = end
        self.nodes = np.asarray(node_times)

    def figure_sample(self, max_points: int) -> tuple[F64, F64]:
        """About ``max_points`` of the points (base_link) and their times, for the previews."""
        step = max(len(self.times) // max(max_points, 1), 1)
        return self.points_base[::step].copy(), self.times[::step].copy()


def refine(
    log: Path,
    trajectory: Path,
    out: Path,
    config: RefineConfig,
    sensors: SensorOptions = SensorOptions(),
    gating: GatingConfig = GatingConfig(),
    *,
    progress: ProgressFactory | None = None,
) -> Section:
    """Read the log and ``trajectory``, refine, write the outputs into ``out``; returns the
    report section. ``cloud.laz`` holds every point ``cloud_unwound.laz`` does (the same gates,
    the same slice numbering), placed by the refined trajectory."""
    check_output_dir(out)
    initial = read_tum(trajectory)
    gate = gating.gating()
    with open_log(log) as opened:
        resolved = resolve_sensors(opened, sensors, profiler=False)
        scanner = resolved.require_scanner()
        initial = with_carrier_lean(initial, resolved.rig().carrier_lean_deg)
        if scanner.kind != "pointcloud2":
            raise StageError(
                "refine needs a PointCloud2 scanner topic (the actuated lidar is not supported yet)"
            )
        bar = (
            progress("refine: reading", scanner.messages, "slices")
            if progress is not None
            else nullcontext(None)
        )
        slices: list[PointSlice] = []
        with bar as advance:
            for piece in opened.slices(scanner.topic):
                slices.append(piece)
                if advance is not None:
                    advance(1)
    if not slices:
        raise StageError(f"{log}: topic {scanner.topic} holds no point clouds")
    T_base_scanner, offset = scanner.T_base_mount, scanner.time_offset
    points = _Points(slices, T_base_scanner, offset, gate, (initial.start, initial.end))
    poses0 = initial.interpolate_matrices(points.nodes)
    bar = (
        progress("refine", config.section_iterations + config.semirigid_iterations, "iterations")
        if progress is not None
        else nullcontext(None)
    )
    with bar as advance:
        result = refine_trajectory(
            points.points_base,
            points.times,
            points.node_of_point,
            points.nodes,
            poses0,
            params_from(config, RefineParams),
            progress=advance,
        )
    refined = _padded(points.nodes, poses0, result.poses, initial, points.times)
    # the previews need a sample, the report the counts: the points themselves are let go
    # before the cloud is placed (the slices hold the same points)
    figure_points, figure_times = points.figure_sample(config.figure_points)
    counts = {"slices": len(points.nodes), "points": len(points.times)}
    nodes = points.nodes
    del points
    with staged_outputs(out) as stage:  # the trajectory and its cloud appear together
        write_tum(stage / "trajectory.tum", refined)
        # streamed as unwind writes cloud_unwound.laz: memory holds one batch of the cloud
        with CloudWriter(stage / "cloud.laz", slice_extra=len(slices) > 65536) as writer:
            for cloud in unwind_slices(
                slices, refined, T_base_scanner, gating=gate, time_offset=offset
            ):
                writer.write(cloud)
    del slices
    try:
        _figures(out, nodes, figure_points, figure_times, poses0, result.poses)
    except Exception as err:  # a preview must never fail the stage
        logger.warning("refine: no preview PNGs (%s)", err)
    return _section(log, trajectory, scanner.topic, counts, result, config)


def _section(
    log: Path,
    trajectory: Path,
    topic: str,
    counts: dict[str, int],
    result: RefineResult,
    config: RefineConfig,
) -> Section:
    iterations: list[IterationStats] = result.iterations
    semirigid = [it for it in iterations if it.stage == "semirigid"]
    return {
        "log": str(log),
        "trajectory_in": str(trajectory),
        "topic": topic,
        "slices": counts["slices"],
        "points": counts["points"],
        "points_sections": result.points_sections,
        "points_semirigid": result.points_semirigid,
        "links": semirigid[-1].links if semirigid else (iterations[-1].links if iterations else 0),
        "pairs": semirigid[-1].pairs if semirigid else 0,
        "rms_before_mm": round(iterations[0].rms_m * 1000, 3) if iterations else 0.0,
        "floor_height": result.floor_height,
        "gait_step_hz": result.gait_step_hz,
        "converged": result.converged,
        "coarse": result.coarse.as_dict() if result.coarse is not None else None,
        "iterations": [it.as_dict() for it in iterations],
        "robust": {
            "kernel": config.robust_kernel,
            "c": config.robust_c,
            "scale_m": semirigid[-1].robust_scale_m if semirigid else None,
            "mean_weight": semirigid[-1].mean_weight if semirigid else None,
            "downweighted": semirigid[-1].downweighted if semirigid else None,
        },
        "settings": config.model_dump(),
        "outputs": list(OUTPUTS),
    }


def _padded(nodes: F64, before: F64, after: F64, initial: Trajectory, times: F64) -> Trajectory:
    """The refined poses, plus the first/last slice's correction carried to the first/last point
    time so that no point of the end slices falls outside the trajectory."""
    t_all, T_all = [nodes], [after]
    t0, t1 = float(times.min()), float(times.max())
    if t0 < nodes[0]:
        C = after[0] @ invert(before[0])
        t_all.insert(0, np.array([t0]))
        T_all.insert(0, (C @ initial.interpolate_matrices([t0]))[None][0])
    if t1 > nodes[-1]:
        C = after[-1] @ invert(before[-1])
        t_all.append(np.array([t1]))
        T_all.append((C @ initial.interpolate_matrices([t1]))[None][0])
    return Trajectory.from_matrices(np.concatenate(t_all), np.concatenate(T_all))


def _top_view(xyz: F64) -> tuple[F64, tuple[float, float, float, float]]:
    """The top view as an image: the points per cell on a log scale (walls, seen edge-on from
    above, gather the most; NaN where empty) and its extent for ``imshow``. An image draws in a
    fraction of the time of a scatter of the 400k figure points (3.5 s of the paper survey's
    refine), and a doubled wall shows as two lines in it as in the scatter."""
    lo, hi = column_min(xyz[:, :2]), column_max(xyz[:, :2])
    size = max(float(np.max(hi - lo)) / 800.0, 1e-3)
    shape = (np.floor((hi - lo) / size).astype(np.int64) + 1)[::-1]  # rows: y, columns: x
    ij = np.floor((xyz[:, :2] - lo) / size).astype(np.int64)
    count = np.bincount(ij[:, 1] * shape[1] + ij[:, 0], minlength=int(np.prod(shape)))
    density = np.where(count > 0, np.log1p(count), np.nan)
    x1, y1 = lo + shape[::-1] * size
    return density.reshape(shape), (float(lo[0]), float(x1), float(lo[1]), float(y1))


def _figures(out: Path, nodes: F64, points_base: F64, times: F64, before: F64, after: F64) -> None:
    """Before/after previews: a top view, and a vertical section across the path at mid-survey."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lasermap_cli.io.atomic import atomic_path
    from lasermap_cli.semirigid.poses import interpolate_points

    clouds = [
        interpolate_points(nodes, P[:, :3, :3], P[:, :3, 3], times, points_base)
        for P in (before, after)
    ]
    fig, axes = plt.subplots(1, 2, figsize=(14, 7), sharex=True, sharey=True)
    for ax, xyz, title in zip(axes, clouds, ("before", "after"), strict=True):
        density, extent = _top_view(xyz)
        ax.imshow(density, origin="lower", extent=extent, cmap="magma_r", interpolation="none")
        ax.plot(after[:, 0, 3], after[:, 1, 3], "-", color="tab:blue", lw=0.6)
        ax.set_title(f"refine: top view, {title}")
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")
    with atomic_path(out / "refine_top.png") as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)
    # vertical section: a 10 cm slab through the mid-survey pose, across the walking direction
    mid = len(nodes) // 2
    centre = after[mid, :3, 3]
    heading = after[min(mid + 10, len(nodes) - 1), :3, 3] - after[max(mid - 10, 0), :3, 3]
    heading[2] = 0.0
    heading /= max(float(np.linalg.norm(heading)), 1e-9)
    lateral = np.array([-heading[1], heading[0], 0.0])
    fig, axes = plt.subplots(1, 2, figsize=(14, 5), sharex=True, sharey=True)
    for ax, xyz, title in zip(axes, clouds, ("before", "after"), strict=True):
        slab = np.abs((xyz - centre) @ heading) < 0.05
        ax.scatter((xyz[slab] - centre) @ lateral, xyz[slab, 2], s=0.3, c="k", linewidths=0)
        ax.set_title(f"refine: vertical section across the path, {title}")
        ax.set_aspect("equal")
        ax.set_xlabel("across the path (m)")
    axes[0].set_ylabel("z (m)")
    with atomic_path(out / "refine_section.png") as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)
