"""``lasermap calibrate``: the 3D sensor's mount from the entropy of the unwound cloud."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from lasermap_cli.calibration.calibrate import CalibrationResult, MountProblem
    from lasermap_cli.config.calibrate import CalibrateConfig
    from lasermap_cli.geometry.trajectory import Trajectory


def calibrate(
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
        help="Calibrated rig YAML to write (report.json and calibrate.png go beside it).",
    ),
    rig: Path | None = typer.Option(
        None,
        "--rig",
        exists=True,
        dir_okay=False,
        help="Prior rig YAML (default: the log's /tf_static); other sensors are copied through.",
    ),
    params: str | None = typer.Option(
        None,
        "--params",
        help="Comma-separated parameters: x,y,z,roll,pitch,yaw,time_offset "
        "(default: the six of the pose).",
    ),
    scanner_topic: str | None = typer.Option(
        None, help="PointCloud2 (or actuated LaserScan) topic of the 3D sensor (default: detected)."
    ),
    config: Path | None = typer.Option(
        None,
        "--config",
        exists=True,
        dir_okay=False,
        help="YAML overriding the defaults of configs/calibrate.yaml.",
    ),
) -> None:
    """Calibrate the 3D sensor's mount relative to base_link by minimising the Rényi quadratic
    entropy of the unwound cloud (closest points, Sheehan et al. 2012) with Powell, coarse to
    fine in the kernel σ. Parameters the survey cannot observe (e.g. the scanner's height when
    the rig only yaws) are held at the prior and reported. Writes the rig (same schema as the
    input), calibrate.png (a slice through the cloud before/after, the entropy per iteration)
    and the "calibrate" section of report.json beside it.

    Example:

        lasermap calibrate survey/survey.bag -t out/trajectory_2d.tum -o out/rig.yaml
    """
    from lasermap_cli.config.base import load_config
    from lasermap_cli.config.calibrate import CalibrateConfig
    from lasermap_cli.progress import progress_bar

    overrides: dict[str, Any] = {}
    if params is not None:
        overrides["parameters"] = [p.strip() for p in params.split(",") if p.strip()]
    cfg = load_config(CalibrateConfig, config, **overrides)
    figures = run_stage(
        log, trajectory, out, cfg, rig=rig, scanner_topic=scanner_topic, progress=progress_bar
    )
    final = figures["final"]
    held = figures["held_at_prior"]
    typer.echo(
        f"calibrate: translation {final['translation']} m, rpy {final['rotation_rpy_deg']} deg"
        + (f", held at the prior: {', '.join(held)}" if held else "")
        + f"; {figures['evaluations']} evaluations in {figures['wall_s']:.1f} s → {out}"
    )


def build_pool(
    source: Any,
    trajectory: Trajectory,
    cfg: CalibrateConfig,
    *,
    time_margin: float = 0.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A random subset (about ``cfg.pool_points``) of the sensor's gated points in its mount
    frame, with their times, inside the trajectory's span."""
    import numpy as np

    from lasermap_cli.commands.unwind import gating_of
    from lasermap_cli.unwind import UnwindStats

    rng = np.random.default_rng(cfg.seed)
    stats = UnwindStats()
    xyz_parts: list[NDArray[np.float64]] = []
    time_parts: list[NDArray[np.float64]] = []
    rate: float | None = None
    lo, hi = trajectory.start + time_margin, trajectory.end - time_margin
    for xyz, times, *_ in source.batches(gating_of(cfg), 1_000_000, stats):
        if rate is None:
            per_slice = stats.points_in / max(stats.slices, 1)
            rate = min(1.0, cfg.pool_points / max(per_slice * source.messages, 1.0))
        keep = (times >= lo) & (times <= hi)
        if rate < 1.0:
            keep &= rng.random(len(times)) < rate
        xyz_parts.append(xyz[keep])
        time_parts.append(times[keep])
    if not xyz_parts:
        return np.zeros((0, 3)), np.zeros(0)
    return np.concatenate(xyz_parts), np.concatenate(time_parts)


def run_stage(
    log: Path,
    trajectory: Path,
    out: Path,
    cfg: CalibrateConfig,
    *,
    rig: Path | None = None,
    scanner_topic: str | None = None,
    progress: Any = None,
) -> dict[str, Any]:
    """Calibrate the log's 3D sensor along ``trajectory``; write the rig ``out``, calibrate.png
    and the "calibrate" report section beside it; returns the figures. ``progress`` is a factory
    like `lasermap_cli.progress.progress_bar` (None: no bar). Also used by the pipeline."""
    from contextlib import nullcontext

    from lasermap_cli.calibration.calibrate import calibrate_mount, scanner_problem
    from lasermap_cli.commands.unwind import open_sensor
    from lasermap_cli.errors import StageError
    from lasermap_cli.io.logs import open_log
    from lasermap_cli.io.rig import Rig, read_rig, write_rig
    from lasermap_cli.io.trajectories import read_tum
    from lasermap_cli.report import stage_clock, update_report

    traj = read_tum(trajectory)
    rig_data = read_rig(rig) if rig is not None else None
    margin = cfg.max_time_offset if "time_offset" in cfg.parameters else 0.0
    with stage_clock() as clock, open_log(log) as opened:
        source = open_sensor(opened, rig_data, scanner_topic)
        xyz, times = build_pool(source, traj, cfg, time_margin=margin)
        if len(xyz) < 1000:
            raise StageError(
                f"calibrate: only {len(xyz)} points of {source.topic} lie within the trajectory's "
                f"time span [{traj.start:.3f}, {traj.end:.3f}] s and the range gates"
            )
        problem = scanner_problem(xyz, times, traj, source.T_base_mount, time_margin=margin)
        bar: Any = (
            progress("calibrate", cfg.max_evaluations, "evaluations")
            if progress is not None
            else nullcontext(None)
        )
        with bar as advance:
            result = calibrate_mount(
                problem,
                parameters=cfg.parameters,
                sigmas=cfg.sigmas,
                translation_sigma_max=cfg.translation_sigma_max,
                radius_factor=cfg.radius_factor,
                min_dt=cfg.min_dt,
                query_voxel=cfg.query_voxel,
                max_queries=cfg.max_queries,
                max_neighbours=cfg.max_neighbours,
                reference_voxel_factor=cfg.reference_voxel_factor,
                xtol=cfg.xtol,
                ftol=cfg.ftol,
                max_rounds=cfg.max_rounds,
                move_tolerance=cfg.move_tolerance,
                max_evaluations=cfg.max_evaluations,
                limits={
                    "translation": cfg.max_translation,
                    "rotation": cfg.max_rotation_deg,
                    "time": cfg.max_time_offset,
                },
                weak_ratio=cfg.weak_ratio,
                hold_weak=cfg.hold_weak,
                seed=cfg.seed,
                progress=advance,
            )
        mount = source.mount.with_matrix(result.T_final)
        from dataclasses import replace

        mount = replace(
            mount,
            topic=mount.topic or source.topic,
            time_offset=source.mount.time_offset + result.time_offset,
        )
        base = rig_data if rig_data is not None else _rig_from_log(opened, source.base_frame)
        rig_out: Rig = base.with_sensor(source.role, mount)
        header = (
            f"calibrated by lasermap calibrate (Rényi quadratic entropy + Powell) from {log.name}"
        )
        if result.held:
            header += (
                f"\nheld at the prior (unobservable from this survey): {', '.join(result.held)}"
            )
        write_rig(out, rig_out, header=header)
        png = out.parent / "calibrate.png"
        _write_png(png, problem, result, traj)
    summary = result.summary()
    figures = clock.figures()
    content: dict[str, Any] = {
        "topic": source.topic,
        "sensor": source.role,
        "trajectory": str(trajectory),
        **summary,
        "calibration_wall_s": summary["wall_s"],
        **figures,
        "outputs": [out.name, png.name],
    }
    update_report(out.parent, "calibrate", content)
    return content


def _rig_from_log(opened: Any, base_frame: str) -> Any:
    """The profiler's mount from the log's tf (when there is one), as the rest of the rig."""
    from lasermap_cli.errors import LasermapError
    from lasermap_cli.io.logs import detect_topics
    from lasermap_cli.io.rig import Rig, SensorMount

    sensors: dict[str, SensorMount] = {}
    try:
        topic = detect_topics(opened, require_scanner=False).profiler
        if topic is not None:
            for scan in opened.scans(topic):
                T = opened.extrinsic(base_frame, scan.frame_id)
                if T is not None:
                    sensors["profiler"] = SensorMount.from_matrix(scan.frame_id, T, topic=topic)
                break
    except LasermapError:
        pass
    return Rig(base_frame=base_frame, sensors=sensors)


def _write_png(
    path: Path, problem: MountProblem, result: CalibrationResult, trajectory: Trajectory
) -> None:
    """A thin horizontal slab through the cloud (walls as lines) before and after, and the
    entropy per Powell iteration."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from lasermap_cli.calibration.calibrate import map_points
    from lasermap_cli.io.atomic import atomic_path

    rng = np.random.default_rng(0)
    idx = np.arange(len(problem.points), dtype=np.int64)
    if len(idx) > 600_000:
        idx = np.sort(rng.choice(idx, 600_000, replace=False))
    before = map_points(problem, {}, idx)
    after = map_points(problem, result.values_final, idx)
    z0 = float(np.median(trajectory.translations[:, 2])) + 0.3
    slabs = [xyz[np.abs(xyz[:, 2] - z0) < 0.05, :2] for xyz in (before, after)]
    # zoom: the 6 m window around the densest 2 m cell of the calibrated slab
    centre = np.median(after[:, :2], axis=0)
    if len(slabs[1]):
        cells = np.floor(slabs[1] / 2.0).astype(np.int64)
        keys, counts = np.unique(cells, axis=0, return_counts=True)
        centre = (keys[np.argmax(counts)] + 0.5) * 2.0
    fig = plt.figure(figsize=(18, 10))
    grid = fig.add_gridspec(2, 3)
    titles = ("prior", "calibrated")
    for col, (slab, title) in enumerate(zip(slabs, titles, strict=True)):
        for row in range(2):
            ax = fig.add_subplot(grid[row, col])
            ax.scatter(slab[:, 0], slab[:, 1], s=0.2 if row == 0 else 1.0, c="k", linewidths=0)
            ax.plot(trajectory.translations[:, 0], trajectory.translations[:, 1], "r-", lw=0.5)
            ax.set_aspect("equal")
            if row == 1:
                ax.set_xlim(centre[0] - 3.0, centre[0] + 3.0)
                ax.set_ylim(centre[1] - 3.0, centre[1] + 3.0)
            zoom = " (zoom)" if row == 1 else ""
            ax.set_title(f"{title}: horizontal slab z = {z0:.2f} ± 0.05 m{zoom}")
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)")
    ax = fig.add_subplot(grid[:, 2])
    start = 0
    for stage in result.stages:
        xs = np.arange(start, start + len(stage.entropy))
        h = np.asarray(stage.entropy) - stage.entropy[0]
        ax.plot(xs, h, "o-", ms=3, label=f"σ = {stage.sigma * 100:.1f} cm")
        start += len(stage.entropy)
    ax.set_xlabel("Powell iteration (pairs redrawn at each round)")
    ax.set_ylabel("Rényi quadratic entropy − its value at the stage's start")
    ax.legend()
    ax.set_title(f"{result.evaluations} evaluations, {result.wall_s:.1f} s")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
