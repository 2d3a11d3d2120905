"""Stage calibrate: the 3D sensor's mount (and an actuated laser's link on its motor) by
Rényi-entropy minimisation (``rig.yaml``, ``calibrate.png``)."""

from __future__ import annotations

import logging
from contextlib import nullcontext
from dataclasses import replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.calibration.calibrate import (
    CalibrationParams,
    CalibrationResult,
    MountProblem,
    calibrate_mount,
    map_points,
)
from lasermap_cli.calibration.pool import (
    detect_axis,
    laser_link_problem,
    mount_problem,
    sample_pool,
)
from lasermap_cli.calibration.profiler import (
    PROFILER_PARAMETERS,
    ProfilerFit,
    ProfilerFitParams,
    fit_profiler_mount,
)
from lasermap_cli.config.base import params_from
from lasermap_cli.config.calibrate import CalibrateConfig
from lasermap_cli.config.gating import GatingConfig
from lasermap_cli.errors import StageError
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.atomic import check_output_file, staged_outputs
from lasermap_cli.io.logs import open_log
from lasermap_cli.io.rig import SensorMount, write_rig
from lasermap_cli.io.sensors import (
    JointMotion,
    ResolvedProfiler,
    ResolvedScanner,
    SensorOptions,
    resolve_sensors,
)
from lasermap_cli.io.trajectories import read_tum
from lasermap_cli.pipeline import ProgressFactory, Section, StageContext
from lasermap_cli.semirigid.gait import with_carrier_lean
from lasermap_cli.stages.unwind import scanner_section

__all__ = ["calibrate", "run"]

logger = logging.getLogger(__name__)

F64 = NDArray[np.float64]
#: fewest pool points a calibration is attempted with
MIN_POOL = 1000
#: gait strength below which the carrier counts as standing (report only)
STANDING = 0.2


def run(ctx: StageContext) -> Section:
    """The pipeline's calibrate stage."""
    assert isinstance(ctx.config, CalibrateConfig)
    return calibrate(
        ctx.log,
        ctx.path("trajectory_2d.tum"),
        ctx.path("rig.yaml"),
        ctx.config,
        ctx.sensors,
        ctx.gating,
        progress=ctx.progress,
    )


def calibrate(
    log: Path,
    trajectory: Path,
    out: Path,
    config: CalibrateConfig,
    sensors: SensorOptions = SensorOptions(),
    gating: GatingConfig = GatingConfig(),
    *,
    progress: ProgressFactory | None = None,
) -> Section:
    """Calibrate the log's 3D sensor along ``trajectory``; write the rig ``out`` (every sensor,
    the calibrated one replaced) and calibrate.png beside it; returns the report section."""
    check_output_file(out)
    traj = read_tum(trajectory)
    params = params_from(config, CalibrationParams)
    margin = config.max_time_offset if "time_offset" in config.parameters else 0.0
    with open_log(log) as opened:
        resolved = resolve_sensors(opened, sensors, profiler="optional")
        scanner = resolved.require_scanner()
        prior_lean = resolved.rig().carrier_lean_deg
        traj = with_carrier_lean(traj, prior_lean)
        pool = sample_pool(
            opened,
            scanner,
            gating.gating(),
            (traj.start + margin, traj.end - margin),
            config.pool_points,
            config.seed,
        )
    if len(pool) < MIN_POOL:
        raise StageError(
            f"calibrate: only {len(pool)} points of {scanner.topic} lie within the trajectory's "
            f"time span [{traj.start:.3f}, {traj.end:.3f}] s and the range gates"
        )
    axis_scores: dict[str, float] | None = None
    if isinstance(scanner.motion, JointMotion) and not scanner.axis_known:
        scanner, axis_scores = detect_axis(
            pool,
            scanner,
            traj,
            sigma=max(config.sigmas),
            query_voxel=config.query_voxel,
            max_queries=config.max_queries,
            min_dt=config.min_dt,
            seed=config.seed,
        )
    prior = mount_problem(pool, scanner, traj, time_margin=margin)
    bar = (
        progress("calibrate", config.max_evaluations, "evaluations")
        if progress is not None
        else nullcontext(None)
    )
    with bar as advance:
        result = calibrate_mount(prior, params, progress=advance)
        calibrated = _calibrated(scanner, result)
        laser_result = None
        if _laser_link_free(scanner):
            laser_params = replace(
                params,
                parameters=tuple(p for p in params.parameters if p not in ("time_offset", "lean")),
            )
            link = laser_link_problem(pool, calibrated, traj, time_margin=margin)
            laser_result = calibrate_mount(link, laser_params, progress=advance)
            calibrated = _with_laser_link(calibrated, laser_result.T_final)
    lean = prior_lean + result.lean_deg
    rig_out = replace(
        resolved.rig().with_sensor(calibrated.role, calibrated.mount), carrier_lean_deg=lean
    )
    leaned = with_carrier_lean(traj, result.lean_deg)  # the calibrated mount's trajectory
    final = mount_problem(pool, calibrated, leaned, time_margin=margin)
    profiler_report: Section | None = None
    if config.profiler and resolved.profiler is not None and resolved.profiler.source != "base":
        fit = _fit_profiler(log, resolved.profiler, leaned, final, config)
        if fit is not None:
            profiler_report = {"topic": resolved.profiler.topic, **fit.summary()}
            if len(fit.held) < len(PROFILER_PARAMETERS):
                mount = resolved.profiler.mount.with_matrix(fit.T_final)
                rig_out = rig_out.with_sensor("profiler", mount)
    png = out.parent / "calibrate.png"
    with staged_outputs(out.parent) as stage:  # the rig and its figure appear together
        write_rig(stage / out.name, rig_out, header=_header(log, result, laser_result))
        results = [result, *([laser_result] if laser_result else [])]
        _write_png(stage / png.name, prior, final, results, traj)
    summary = result.summary()
    section: Section = {
        "topic": scanner.topic,
        **scanner_section(scanner),
        "trajectory": str(trajectory),
        **summary,
        "calibration_wall_s": summary["wall_s"],
        "outputs": [out.name, png.name],
    }
    section["carrier"] = _carrier_section(prior, result, prior_lean)
    if profiler_report is not None:
        section["profiler"] = profiler_report
    if laser_result is not None:
        section["laser_link"] = laser_result.summary()
    if axis_scores is not None:
        assert isinstance(calibrated.motion, JointMotion)
        section["axis"] = {"detected": list(calibrated.motion.axis), "entropy": axis_scores}
    return section


def _fit_profiler(
    log: Path,
    profiler: ResolvedProfiler,
    trajectory: Trajectory,
    scanner_cloud: MountProblem,
    config: CalibrateConfig,
) -> ProfilerFit | None:
    """The profiler's roll, pitch and height against the calibrated scanner cloud, from
    ``config.profiler_scans`` scans spread over the trajectory (None: no scan inside it)."""
    step = max(1, profiler.messages // config.profiler_scans)
    xyz: list[F64] = []
    times: list[F64] = []
    with open_log(log) as opened:
        for k, scan in enumerate(opened.scans(profiler.topic)):
            t = scan.beam_times[scan.valid] + profiler.mount.time_offset
            if k % step or not len(t) or t[0] < trajectory.start or t[-1] > trajectory.end:
                continue
            xy = scan.points()
            xyz.append(np.column_stack([xy, np.zeros(len(xy))]))
            times.append(t)
    if not xyz:
        return None
    reference = map_points(scanner_cloud, {})
    return fit_profiler_mount(
        np.concatenate(xyz),
        np.concatenate(times),
        trajectory,
        profiler.mount.T_base_sensor,
        reference,
        ProfilerFitParams(seed=config.seed),
    )


def _carrier_section(problem: MountProblem, result: CalibrationResult, prior: float) -> Section:
    """What the survey says about the carrier's lean: the share of the pool recorded standing
    (what tells a lean from the mount's pitch) and whether the lean was estimated."""
    standing = float(np.mean(problem.gait < STANDING)) if problem.gait is not None else 0.0
    state = (
        "estimated" if "lean" in result.free else "held" if "lean" in result.held else "not asked"
    )
    return {
        "standing_share": round(standing, 4),
        "lean": state,
        "lean_deg": round(prior + result.lean_deg, 4),
    }


def _laser_link_free(scanner: ResolvedScanner) -> bool:
    a = scanner.mount.actuation
    return scanner.motion is not None and a is not None and "laser" in a.calibrate


def _calibrated(scanner: ResolvedScanner, result: CalibrationResult) -> ResolvedScanner:
    """The scanner with the calibrated mount (and a detected joint axis written into it)."""
    mount: SensorMount = scanner.mount.with_matrix(result.T_final)
    mount = replace(mount, time_offset=scanner.mount.time_offset + result.time_offset)
    a = mount.actuation
    if a is not None and isinstance(scanner.motion, JointMotion):
        mount = replace(mount, actuation=replace(a, joint_axis=scanner.motion.axis))
    return scanner.with_mount(mount)


def _with_laser_link(scanner: ResolvedScanner, T_moving_laser: F64) -> ResolvedScanner:
    a = scanner.mount.actuation
    assert a is not None
    return scanner.with_mount(replace(scanner.mount, actuation=a.with_laser_matrix(T_moving_laser)))


def _header(log: Path, result: CalibrationResult, laser: CalibrationResult | None) -> str:
    header = f"calibrated by lasermap calibrate (Rényi quadratic entropy + Powell) from {log.name}"
    held = [*result.held, *(f"laser {p}" for p in (laser.held if laser else ()))]
    if held:
        header += f"\nheld at the prior (unobservable from this survey): {', '.join(held)}"
    return header


def _write_png(
    path: Path,
    before: MountProblem,
    after: MountProblem,
    results: list[CalibrationResult],
    trajectory: Trajectory,
) -> None:
    """A thin horizontal slab through the cloud (walls as lines) before and after, and the
    entropy per Powell iteration."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lasermap_cli.io.atomic import atomic_path

    rng = np.random.default_rng(0)
    clouds = []
    for problem in (before, after):
        idx = np.arange(len(problem.points), dtype=np.int64)
        if len(idx) > 600_000:
            idx = np.sort(rng.choice(idx, 600_000, replace=False))
        clouds.append(map_points(problem, {}, idx))
    z0 = float(np.median(trajectory.translations[:, 2])) + 0.3
    slabs = [xyz[np.abs(xyz[:, 2] - z0) < 0.05, :2] for xyz in clouds]
    # zoom: the 6 m window around the densest 2 m cell of the calibrated slab
    centre = np.median(clouds[1][:, :2], axis=0)
    if len(slabs[1]):
        cells = np.floor(slabs[1] / 2.0).astype(np.int64)
        keys, counts = np.unique(cells, axis=0, return_counts=True)
        centre = (keys[np.argmax(counts)] + 0.5) * 2.0
    fig = plt.figure(figsize=(18, 10))
    grid = fig.add_gridspec(2, 3)
    for col, (slab, title) in enumerate(zip(slabs, ("prior", "calibrated"), strict=True)):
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
    for block, result in zip(("", "laser: "), results, strict=False):
        for stage in result.stages:
            xs = np.arange(start, start + len(stage.entropy))
            h = np.asarray(stage.entropy) - stage.entropy[0]
            ax.plot(xs, h, "o-", ms=3, label=f"{block}σ = {stage.sigma * 100:.1f} cm")
            start += len(stage.entropy)
    ax.set_xlabel("Powell iteration (pairs redrawn at each round)")
    ax.set_ylabel("Rényi quadratic entropy − its value at the stage's start")
    ax.legend()
    evaluations = sum(r.evaluations for r in results)
    wall = sum(r.wall_s for r in results)
    ax.set_title(f"{evaluations} evaluations, {wall:.1f} s")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
