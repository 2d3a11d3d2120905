"""``lasermap refine``: semi-rigid SLAM — a 6-DoF pose per scanner slice until the cloud agrees."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer


def refine(
    log: Path = typer.Argument(
        ..., exists=True, help="ROS 1 .bag, ROS 2 bag folder or .mcap file."
    ),
    trajectory: Path = typer.Option(
        ...,
        "--trajectory",
        "-t",
        exists=True,
        dir_okay=False,
        help="Input trajectory of base_link in map (TUM), e.g. OUT/trajectory_2d.tum.",
    ),
    out: Path = typer.Option(..., "--out", "-o", help="Output folder (created if missing)."),
    rig: Path | None = typer.Option(
        None,
        "--rig",
        exists=True,
        dir_okay=False,
        help="Rig YAML (e.g. a calibrated OUT/rig.yaml); its 'scanner' extrinsic replaces /tf_static.",
    ),
    scanner_topic: str | None = typer.Option(
        None, help="PointCloud2 topic of the 3D scanner (default: the rig's, else detected)."
    ),
    config: Path | None = typer.Option(
        None,
        "--config",
        exists=True,
        dir_okay=False,
        help="YAML overriding the defaults of configs/refine.yaml.",
    ),
) -> None:
    """Deform the whole trajectory in 6 DoF until the cloud agrees with itself (Elseberg,
    Borrmann, Nüchter: 6DOF semi-rigid SLAM). Every scanner slice gets its own pose; closest
    points recorded far apart in time, the original slice-to-slice motion and a floor plane are
    balanced in one sparse least-squares problem, re-paired until it converges. Writes
    OUT/trajectory.tum (one pose per slice), OUT/cloud.laz, OUT/refine_top.png and
    OUT/refine_section.png (before/after) and the "refine" section of OUT/report.json.

    Example:

        lasermap refine survey/survey.bag -t out/trajectory_2d.tum --rig out/rig.yaml -o out
    """
    from lasermap_cli.config.base import load_config
    from lasermap_cli.config.refine import RefineConfig
    from lasermap_cli.progress import progress_bar

    cfg = load_config(RefineConfig, config)
    figures = run_stage(
        log,
        out,
        cfg,
        trajectory=trajectory,
        rig=rig,
        scanner_topic=scanner_topic,
        progress=progress_bar,
    )
    last = figures["iterations"][-1] if figures["iterations"] else {}
    typer.echo(
        f"refine: {figures['slices']} slices, {figures['links']} links, "
        f"residual {figures['rms_before_mm']:.1f} → {last.get('rms_m', 0.0) * 1000:.1f} mm, "
        f"{figures['wall_s']:.0f} s → {out}"
    )


def _scanner_extrinsic(opened: Any, rig: Any, base_frame: str, frame: str) -> Any:
    """``T_base_scanner``: the rig file's, else the log's tf; an error when neither has it."""

    from lasermap_cli.errors import ConfigError

    if rig is not None and "scanner" in rig.sensors:
        return rig.sensors["scanner"].T_base_sensor, rig.sensors["scanner"].time_offset
    T = opened.extrinsic(base_frame, frame)
    if T is not None:
        return T, 0.0
    raise ConfigError(
        f"no transform {base_frame} → {frame or '?'} in the log; pass --rig with a 'scanner' sensor"
    )


def run_stage(
    log: Path,
    out: Path,
    cfg: Any,
    *,
    trajectory: Path,
    rig: Path | None = None,
    scanner_topic: str | None = None,
    progress: Any = None,
) -> dict[str, Any]:
    """Read the log and trajectory, refine, write the outputs and the report section; returns
    the report figures. ``progress`` is a factory like `lasermap_cli.progress.progress_bar`."""
    import logging
    from contextlib import nullcontext

    import numpy as np

    from lasermap_cli.cloud import Cloud
    from lasermap_cli.errors import StageError
    from lasermap_cli.io.clouds import write_cloud
    from lasermap_cli.io.logs import detect_topics, open_log
    from lasermap_cli.io.rig import read_rig
    from lasermap_cli.io.trajectories import read_tum, write_tum
    from lasermap_cli.report import stage_clock, update_report
    from lasermap_cli.semirigid import refine_trajectory
    from lasermap_cli.semirigid.semirigid import IterationStats
    from lasermap_cli.unwind import Gating, gate_mask, unwind_slices

    logger = logging.getLogger("lasermap_cli.commands.refine")
    rig_data = read_rig(rig) if rig is not None else None
    initial = read_tum(trajectory)
    gating = Gating(min_range=cfg.min_range, max_range=cfg.max_range)
    with stage_clock() as clock, open_log(log) as opened:
        if scanner_topic is None and rig_data is not None and "scanner" in rig_data.sensors:
            scanner_topic = rig_data.sensors["scanner"].topic
        found = detect_topics(opened, scanner_topic=scanner_topic, require_profiler=False)
        if found.scanner is None or found.scanner_kind != "pointcloud2":
            raise StageError(
                "refine needs a PointCloud2 scanner topic (the actuated lidar is not supported yet)"
            )
        topic = found.scanner
        base_frame = rig_data.base_frame if rig_data is not None else "base_link"
        total = opened.topics()[topic].count
        slices = []
        bar = progress("refine: reading", total, "slices") if progress else nullcontext(None)
        with bar as advance:
            for piece in opened.slices(topic):
                slices.append(piece)
                if advance is not None:
                    advance(1)
        if not slices:
            raise StageError(f"{log}: topic {topic} holds no point clouds")
        T_base_scanner, offset = _scanner_extrinsic(
            opened, rig_data, base_frame, slices[0].frame_id
        )
        # --- arrays: points in base_link, their times, their slice (node) and the node times
        parts_p: list[Any] = []
        parts_t: list[Any] = []
        parts_n: list[Any] = []
        node_times: list[float] = []
        kept: list[Any] = []
        for piece in slices:
            keep, _, _ = gate_mask(piece.xyz, gating)
            times = piece.time[keep] + offset
            keep_t = (times >= initial.start) & (times <= initial.end)
            if np.count_nonzero(keep_t) < 3:
                continue
            xyz = piece.xyz[keep][keep_t]
            times = times[keep_t]
            mid = 0.5 * (float(times.min()) + float(times.max()))
            if node_times and mid <= node_times[-1]:
                mid = node_times[-1] + 1e-6
            parts_p.append(xyz @ T_base_scanner[:3, :3].T + T_base_scanner[:3, 3])
            parts_t.append(times)
            parts_n.append(np.full(len(times), len(node_times), np.int64))
            node_times.append(mid)
            kept.append(piece)
        if len(node_times) < 2:
            raise StageError("refine: fewer than two scanner slices lie within the trajectory")
        points_base = np.concatenate(parts_p)
        times_all = np.concatenate(parts_t)
        node_of_point = np.concatenate(parts_n)
        del parts_p, parts_t, parts_n
        nodes = np.asarray(node_times)
        poses0 = initial.interpolate_matrices(nodes)
        n_iter = cfg.section_iterations + cfg.semirigid_iterations
        bar = progress("refine", n_iter, "iterations") if progress else nullcontext(None)
        params = {
            k: v
            for k, v in cfg.model_dump().items()
            if k not in {"min_range", "max_range", "figure_points"}
        }
        with bar as advance:
            result = refine_trajectory(
                points_base, times_all, node_of_point, nodes, poses0, progress=advance, **params
            )
        refined = _padded(nodes, poses0, result.poses, initial, times_all)
        out.mkdir(parents=True, exist_ok=True)
        write_tum(out / "trajectory.tum", refined)
        clouds = list(
            unwind_slices(kept, refined, T_base_scanner, gating=gating, time_offset=offset)
        )
        cloud = Cloud.concatenate(clouds)
        del clouds
        write_cloud(out / "cloud.laz", cloud)
        try:
            _figures(out, points_base, times_all, nodes, poses0, result.poses, cfg.figure_points)
        except Exception as err:  # a preview must never fail the stage
            logger.warning("refine: no preview PNGs (%s)", err)
    iterations: list[IterationStats] = result.iterations
    semirigid = [it for it in iterations if it.stage == "semirigid"]
    figures: dict[str, Any] = {
        "log": str(log),
        "trajectory_in": str(trajectory),
        "topic": topic,
        "slices": len(nodes),
        "points": len(points_base),
        "points_sections": result.points_sections,
        "points_semirigid": result.points_semirigid,
        "links": semirigid[-1].links if semirigid else (iterations[-1].links if iterations else 0),
        "pairs": semirigid[-1].pairs if semirigid else 0,
        "rms_before_mm": round(iterations[0].rms_m * 1000, 3) if iterations else 0.0,
        "floor_height": result.floor_height,
        "gait_step_hz": result.gait_step_hz,
        "converged": result.converged,
        "iterations": [it.as_dict() for it in iterations],
        "robust": {
            "kernel": cfg.robust_kernel,
            "c": cfg.robust_c,
            "scale_m": semirigid[-1].robust_scale_m if semirigid else None,
            "mean_weight": semirigid[-1].mean_weight if semirigid else None,
            "downweighted": semirigid[-1].downweighted if semirigid else None,
        },
        "settings": cfg.model_dump(),
        "outputs": ["trajectory.tum", "cloud.laz", "refine_top.png", "refine_section.png"],
    }
    figures.update(clock.figures())
    update_report(out, "refine", figures)
    return figures


def _padded(nodes: Any, before: Any, after: Any, initial: Any, times: Any) -> Any:
    """The refined poses, plus the first/last slice's correction carried to the first/last point
    time so that no point of the end slices falls outside the trajectory."""
    import numpy as np

    from lasermap_cli.geometry.se3 import invert
    from lasermap_cli.geometry.trajectory import Trajectory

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


def _figures(
    out: Path,
    points_base: Any,
    times: Any,
    nodes: Any,
    before: Any,
    after: Any,
    max_points: int,
) -> None:
    """Before/after previews: a top view, and a vertical section across the path at mid-survey."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from lasermap_cli.io.atomic import atomic_path
    from lasermap_cli.semirigid.poses import interpolate_points

    step = max(len(times) // max_points, 1)
    pick = np.arange(0, len(times), step)
    clouds = [
        interpolate_points(nodes, P[:, :3, :3], P[:, :3, 3], times[pick], points_base[pick])
        for P in (before, after)
    ]
    fig, axes = plt.subplots(1, 2, figsize=(14, 7), sharex=True, sharey=True)
    for ax, xyz, title in zip(axes, clouds, ("before", "after"), strict=True):
        ax.scatter(xyz[:, 0], xyz[:, 1], s=0.05, c=xyz[:, 2], cmap="viridis", linewidths=0)
        ax.plot(after[:, 0, 3], after[:, 1, 3], "r-", lw=0.6)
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
