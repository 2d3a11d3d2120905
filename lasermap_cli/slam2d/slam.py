"""2D SDF-SLAM of the horizontal profiler: TSD-grid tracking, RANSAC + ICP, submaps, loop closure.

Per scan (the reference system: a TSD grid SLAM without IMU or odometry):

1. predict the sensor pose with constant velocity (``v`` from the last tracked scans, its change
   bounded by ``max_acceleration``; optional zero-velocity detection from the raw range
   change), or with the log's wheel odometry when it has one (`odometry`);
2. ray-cast a virtual scan from the TSD grid at the last pose with the profiler's beams
   (`raycast`) — the model — and its normals (`model_scan`);
3. pre-register with RANSAC (`ransac_2d`; the prediction competes as the identity) — by default
   only when ICP from the prediction fails the check — and refine with point-to-line ICP
   (`icp_point_to_line`, the prediction as a prior so that unobservable directions such as a
   corridor's axis stay predicted); the scene is de-skewed with ``v`` first, and small
   foreground blobs (`foreground_blobs`: people) that the map does not confirm as static are
   left out of the matching (in a corridor a walking person may be the only feature along the
   axis, and ICP would follow them);
4. check the match (overlap, inlier ratio, RMS); a failed scan is not integrated, the prediction
   is kept and the scan reported;
5. integrate the scan into the TSD grids (`integrate_scan`: the distance across the surface,
   observations weighted by the incidence).

Beyond the reference: the scans go into overlapping submaps of ``2·submap_scans`` scans (each
scan is inserted into the two youngest; the older one is the tracking target, as in Cartographer,
Hess et al. 2016). Finished submaps are pose-graph nodes joined by their tracked relative poses;
loop closures between non-consecutive submaps are searched by distance, verified by registration
and voting (`match_submaps`) and the graph optimised (`optimise_pose_graph`). Every scan then
follows its submap's correction.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.io.records import LaserScan
from lasermap_cli.slam2d.dynamic import foreground_blobs
from lasermap_cli.slam2d.icp import (
    IcpResult,
    ModelScan,
    icp_point_to_line,
    model_scan,
    weakest_direction,
)
from lasermap_cli.slam2d.loopclosure import PointMap, match_submaps, point_map, voxel_downsample
from lasermap_cli.slam2d.odometry import ProfilerOdometry
from lasermap_cli.slam2d.posegraph import Edge, compose_pose, optimise_pose_graph, relative_pose
from lasermap_cli.slam2d.ransac import ransac_2d
from lasermap_cli.slam2d.raycast import raycast
from lasermap_cli.slam2d.tsd_grid import TsdGrid, integrate_scan

__all__ = ["LoopClosure", "ScanStatus", "Slam2dParams", "Slam2dResult", "run_slam2d"]

logger = logging.getLogger(__name__)

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class Slam2dParams:
    """Plain parameters of `run_slam2d` (the command builds them from `Slam2dConfig`)."""

    cell_size: float = 0.05
    truncation: float = 0.1
    max_weight: float = 50.0
    model_range: float = 30.0
    dynamic_rejection: bool = True
    blob_max_width: float = 0.7
    blob_min_jump: float = 0.25
    blob_min_beams: int = 3
    static_min_weight: float = 8.0
    deskew: bool = True
    map_normals: bool = True
    max_incidence_deg: float = 80.0
    ransac: str = "fallback"  # always | fallback | off
    ransac_iterations: int = 50
    ransac_subsample: int = 4
    ransac_max_translation: float = 0.3
    ransac_max_rotation_deg: float = 15.0
    ransac_pair_tolerance: float = 0.05
    inlier_distance: float = 0.1
    icp_iterations: int = 20
    icp_max_distance: float = 0.3
    icp_min_distance: float = 0.05
    icp_huber: float = 0.02
    icp_weak_axis_search: float = 0.3
    motion_sigma_xy: float = 0.01
    motion_sigma_yaw_deg: float = 0.5
    range_sigma: float = 0.01
    min_points: int = 20
    min_inlier_ratio: float = 0.6
    max_rms: float = 0.05
    max_prediction_gap: float = 1.0
    velocity_window: int = 1
    max_acceleration: float = 3.0
    stationary_range_change: float = 0.0
    submap_scans: int = 100
    loop_closure: bool = True
    loop_search_radius: float = 5.0
    loop_search_growth: float = 0.05
    loop_min_separation: int = 3
    loop_min_inlier_ratio: float = 0.7
    loop_min_inliers: int = 100
    loop_voxel: float = 0.05
    odometry_sigma_xy: float = 0.02
    odometry_sigma_yaw_deg: float = 0.2
    loop_sigma_xy: float = 0.03
    loop_sigma_yaw_deg: float = 0.3
    seed: int = 0


@dataclass(frozen=True)
class ScanStatus:
    """What happened to one scan."""

    time: float  # mid time of the scan (log time, s)
    matched: bool
    reason: str  # "" when matched; else why not (no returns, low inlier ratio, …)
    inlier_ratio: float
    rms: float
    degenerate: int
    submap: int
    # smallest eigenvalue of the registration's translational JᵀJ: about how many returns
    # constrain the least observed direction (a corridor's axis); NaN when not registered
    weakest_returns: float = float("nan")


@dataclass(frozen=True)
class LoopClosure:
    old: int
    new: int
    relative: F64
    inlier_ratio: float
    inliers: int


@dataclass
class Slam2dResult:
    """Per-scan sensor poses (x, y, yaw) of the profiler in the map frame, and what happened."""

    times: F64
    poses: F64  # after loop closure
    poses_odometry: F64  # as tracked, before loop closure
    status: list[ScanStatus]
    loops: list[LoopClosure]
    submap_poses: F64
    submap_poses_odometry: F64
    loop_candidates: int = 0
    ransac_runs: int = 0
    stationary_scans: int = 0
    odometry_scans: int = 0  # scans predicted with the odometry prior


@dataclass
class _Submap:
    index: int
    first_scan: int
    pose: F64  # T_odom_submap: pose of its first scan
    grid: TsdGrid
    scans: int = 0
    points: list[F64] = field(default_factory=list)  # odom frame, per scan (subsampled)
    positions: list[F64] = field(default_factory=list)  # sensor positions of its scans (odom)
    track: F64 = field(default_factory=lambda: np.zeros((0, 2)))  # same, in the submap frame
    cloud: PointMap | None = None
    centre: F64 = field(default_factory=lambda: np.zeros(2))


def _rot(p: F64, yaw: float) -> F64:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.column_stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1]])


def _stationary(
    previous: F64 | None, ranges: F64, valid: NDArray[np.bool_], threshold: float
) -> bool:
    """True when the 90th percentile of the range change of the beams valid in both scans is
    below ``threshold`` — zero-velocity detection. For range noise σ a static scene gives
    ≈ 2.3σ; walking 5 cm per scan moves the beams ahead by more (people and dropouts are
    under 10 %)."""
    if previous is None or threshold <= 0 or len(previous) != len(ranges):
        return False
    both = valid & np.isfinite(previous)
    if both.sum() < 0.5 * max(valid.sum(), 1):
        return False
    return bool(np.percentile(np.abs(ranges[both] - previous[both]), 90) < threshold)


def _velocity(a: tuple[float, F64], b: tuple[float, F64]) -> F64:
    """Mean (vx, vy, ω) from pose ``a`` to pose ``b``, translation in ``b``'s sensor frame."""
    dt = b[0] - a[0]
    d = (b[1][:2] - a[1][:2]) / dt
    c, s = math.cos(b[1][2]), math.sin(b[1][2])
    w = math.remainder(b[1][2] - a[1][2], 2 * math.pi) / dt
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], w])


def _deskew(pts: F64, dt: F64, vel: F64) -> F64:
    """Move points measured ``dt`` s from the scan's mid time into the mid-time sensor frame.

    ``vel`` = (vx, vy, ω) of the sensor in its own frame (first order in ``dt``).
    """
    a = vel[2] * dt
    c, s = np.cos(a), np.sin(a)
    x = c * pts[:, 0] - s * pts[:, 1] + vel[0] * dt
    y = s * pts[:, 0] + c * pts[:, 1] + vel[1] * dt
    return np.column_stack([x, y])


def run_slam2d(
    scans: Iterable[LaserScan],
    params: Slam2dParams | None = None,
    *,
    initial_pose: F64 | None = None,
    odometry: ProfilerOdometry | None = None,
    progress: Callable[[int], None] | None = None,
) -> Slam2dResult:
    """Track the profiler through ``scans`` (time-ordered) and close loops.

    ``initial_pose`` is the profiler's (x, y, yaw) at the first scan in the map frame (default 0).
    With ``odometry`` the prediction between two scans is its relative motion where it covers
    both (constant velocity elsewhere).
    Returns the profiler poses at each scan's mid time; scans of an unusable geometry (no valid
    return, a failed match) are reported in ``status`` and get the constant-velocity prediction.
    """
    p = params or Slam2dParams()
    rng = np.random.default_rng(p.seed)
    pose = np.zeros(3) if initial_pose is None else np.asarray(initial_pose, np.float64).copy()
    vel = np.zeros(3)
    last_time: float | None = None
    last_ranges: F64 | None = None
    last_pose = pose.copy()
    history: list[tuple[float, F64]] = []  # (time, pose) of the last matched scans
    prev_raw: F64 | None = None  # the previous scan's ranges (NaN: no return)
    stationary = 0
    times: list[float] = []
    poses: list[F64] = []
    status: list[ScanStatus] = []
    scan_submap: list[int] = []
    submaps: list[_Submap] = []
    active: list[_Submap] = []
    edges: list[Edge] = []
    loops: list[LoopClosure] = []
    corrected: list[F64] = []  # current estimate of every finished submap's pose (map frame)
    candidates = 0
    ransac_runs = 0
    odometry_scans = 0
    info_odo = np.diag(
        [
            1 / p.odometry_sigma_xy**2,
            1 / p.odometry_sigma_xy**2,
            1 / math.radians(p.odometry_sigma_yaw_deg) ** 2,
        ]
    )
    info_loop = np.diag(
        [
            1 / p.loop_sigma_xy**2,
            1 / p.loop_sigma_xy**2,
            1 / math.radians(p.loop_sigma_yaw_deg) ** 2,
        ]
    )
    travelled = 0.0

    def new_submap(k: int) -> _Submap:
        sm = _Submap(
            index=len(submaps),
            first_scan=k,
            pose=pose.copy(),
            grid=TsdGrid(
                p.cell_size,
                p.truncation,
                max_weight=p.max_weight,
            ),
        )
        submaps.append(sm)
        return sm

    def finish(sm: _Submap) -> None:
        nonlocal candidates
        pts_odom = np.concatenate(sm.points) if sm.points else np.zeros((0, 2))
        local = _rot(pts_odom - sm.pose[:2], -sm.pose[2])
        local = voxel_downsample(local, p.loop_voxel)
        sm.points = []
        sm.cloud = point_map(local) if len(local) >= 10 else None
        sm.centre = local.mean(axis=0) if len(local) else np.zeros(2)
        track = np.array(sm.positions).reshape(-1, 2)
        sm.track = _rot(track - sm.pose[:2], -sm.pose[2])[:: max(1, len(track) // 50)]
        sm.positions = []
        sm.grid = TsdGrid(p.cell_size, p.truncation)  # free the grid (the final map is rebuilt)
        # pose-graph node: chained from the previous node by the tracked relative pose
        if sm.index == 0:
            corrected.append(sm.pose.copy())
        else:
            prev = submaps[sm.index - 1]
            rel = relative_pose(prev.pose, sm.pose)
            edges.append(Edge(prev.index, sm.index, rel, info_odo))
            corrected.append(compose_pose(corrected[prev.index], rel))
        if not p.loop_closure or sm.cloud is None:
            return
        me = corrected[sm.index]
        my_track = _rot(sm.track, float(me[2])) + me[:2]
        radius = p.loop_search_radius + p.loop_search_growth * travelled
        added = False
        for old in submaps[: max(0, sm.index - p.loop_min_separation + 1)]:
            if old.cloud is None:
                continue
            oc = corrected[old.index]
            old_track = _rot(old.track, float(oc[2])) + oc[:2]
            gap = np.hypot(*(old_track[:, None, :] - my_track[None, :, :]).reshape(-1, 2).T)
            if len(gap) == 0 or gap.min() > radius:
                continue
            candidates += 1
            guess = relative_pose(corrected[old.index], me)
            match = match_submaps(
                old.cloud,
                sm.cloud.points,
                guess,
                min_inlier_ratio=p.loop_min_inlier_ratio,
                min_inliers=p.loop_min_inliers,
                inlier_distance=p.inlier_distance,
            )
            logger.debug(
                "loop %d→%d: ratio %.2f inliers %d eig %.3f %s",
                old.index,
                sm.index,
                match.inlier_ratio,
                match.inliers,
                match.min_eigen,
                "accepted" if match.accepted else "rejected",
            )
            if match.accepted:
                # the registration's own information shape, scaled so that a fully constrained
                # match (normalised eigenvalues ≈ 0.5 per axis) has the configured σ
                info = match.information / 0.5 * info_loop[0, 0]
                # yaw information capped at the configured yaw σ (a congruence keeps it PSD)
                f = math.sqrt(min(1.0, info_loop[2, 2] / max(info[2, 2], 1e-12)))
                info = np.diag([1.0, 1.0, f]) @ info @ np.diag([1.0, 1.0, f])
                info += 1e-6 * np.eye(3)
                edges.append(Edge(old.index, sm.index, match.relative, info, robust=True))
                loops.append(
                    LoopClosure(
                        old.index, sm.index, match.relative, match.inlier_ratio, match.inliers
                    )
                )
                added = True
        if added:
            opt = optimise_pose_graph(np.array(corrected), edges)
            corrected[:] = list(opt)

    for k, scan in enumerate(scans):
        n = len(scan.ranges)
        if scan.angle_increment <= 0:
            raise ValueError(
                f"scan {k}: angle_increment {scan.angle_increment} is not positive "
                "(the log decoder turns clockwise scans around; build LaserScans the same way)"
            )
        t_mid = scan.stamp + scan.time_increment * (n - 1) / 2.0
        ranges = np.asarray(scan.ranges, np.float64)
        valid = scan.valid & (ranges <= p.model_range)
        # 1. predict
        if last_time is not None:
            dt = t_mid - last_time
            odo = odometry.motion(last_time, t_mid) if odometry is not None else None
            if odo is not None:
                pred = compose_pose(pose, odo)
                odometry_scans += 1
            else:
                if dt > p.max_prediction_gap:
                    vel[:] = 0.0  # a long gap: do not extrapolate the walk blindly
                pred = compose_pose(pose, vel * dt)
        else:
            dt = 0.0
            pred = pose.copy()
        reason = ""
        res: IcpResult | None = None
        if last_time is None or not active:
            new_pose = pred
        elif valid.sum() < p.min_points:
            new_pose = pred
            reason = "too few valid returns" if valid.any() else "no valid returns"
        elif _stationary(prev_raw, ranges, valid, p.stationary_range_change):
            # the scene did not change: standing still (a corridor would let ICP wander)
            new_pose = pose.copy()
            vel = np.zeros(3)
            history.clear()
            stationary += 1
        else:
            target = active[0]
            angles = scan.angles
            # 2. model: ray-cast at the last pose, hinted by the last scan's ranges
            hints = last_ranges if last_ranges is not None and len(last_ranges) == n else None
            r_model = raycast(
                target.grid,
                last_pose[:2],
                float(last_pose[2]),
                angles,
                range_min=scan.range_min,
                range_max=min(scan.range_max, p.model_range),
                hints=hints,
            )
            model = model_scan(
                last_pose[:2],
                float(last_pose[2]),
                scan.angle_min,
                scan.angle_increment,
                r_model,
                gradient=target.grid.gradient if p.map_normals else None,
                min_incidence_cos=math.cos(math.radians(p.max_incidence_deg)),
            )
            if model.count < p.min_points:
                new_pose = pred
                reason = "empty model"
            else:
                use = valid
                if p.dynamic_rejection:
                    use = _static_beams(p, target.grid, ranges, valid, angles, pred, scan)
                rv = ranges[use]
                pts = np.column_stack([rv * np.cos(angles[use]), rv * np.sin(angles[use])])
                if p.deskew and scan.time_increment != 0:
                    bt = scan.beam_times[use] - t_mid
                    pts = _deskew(pts, bt, vel)
                res = _register(p, model, pts, pred, rng, force_ransac=p.ransac == "always")
                ransac_runs += p.ransac == "always"
                if not _good(p, res) and p.ransac == "fallback":
                    res = _register(p, model, pts, pred, rng, force_ransac=True)
                    ransac_runs += 1
                if _good(p, res):
                    new_pose = res.pose
                else:
                    new_pose = pred
                    reason = (
                        f"match failed (overlap {res.overlap}, inliers {res.inlier_ratio:.2f}, "
                        f"rms {res.rms:.3f} m)"
                    )
        matched = reason == ""
        prev_raw = np.where(valid, ranges, np.nan)
        # velocity from the tracked motion (sensor frame, per second)
        if matched:
            history.append((t_mid, new_pose.copy()))
            del history[: -p.velocity_window - 1]
            if len(history) >= 2 and history[-1][0] - history[0][0] > 1e-6:
                measured = _velocity(history[0], history[-1])
                if p.max_acceleration > 0 and dt > 0:
                    # a bounded change of the translation velocity: along a direction that a
                    # few far returns observe, ICP's pulls cannot accumulate into a runaway
                    step = p.max_acceleration * dt
                    measured[:2] = vel[:2] + np.clip(measured[:2] - vel[:2], -step, step)
                vel = measured
        elif len(history) and t_mid - history[-1][0] > p.max_prediction_gap:
            history.clear()
        travelled += float(np.hypot(*(new_pose[:2] - pose[:2])))
        pose = new_pose
        last_time = t_mid
        # 5. integrate
        if matched:
            if not active or (k - active[-1].first_scan) >= p.submap_scans:
                active.append(new_submap(k))
            if len(active) > 2:
                finish(active.pop(0))
            r_int = ranges.copy()
            if p.deskew and scan.time_increment != 0 and np.any(vel):
                r0 = np.where(valid, ranges, 0.0)
                full = np.column_stack([r0 * np.cos(scan.angles), r0 * np.sin(scan.angles)])
                bt = scan.beam_times - t_mid
                r_int = np.hypot(*_deskew(np.where(valid[:, None], full, 0.0), bt, vel).T)
            integrate_scan(
                [sm.grid for sm in active],
                pose[:2],
                float(pose[2]),
                scan.angle_min,
                scan.angle_increment,
                r_int,
                valid,
            )
            for sm in active:
                sm.scans += 1
                sm.positions.append(pose[:2].copy())
            sub = np.flatnonzero(valid)[:: max(1, p.ransac_subsample // 2)]
            a = pose[2] + scan.angle_min + scan.angle_increment * sub
            active[-1].points.append(
                pose[:2] + r_int[sub, None] * np.column_stack([np.cos(a), np.sin(a)])
            )
            last_ranges = np.where(valid, r_int, np.nan)
            last_pose = pose.copy()
        else:
            logger.debug("scan %d at %.3f s: %s", k, t_mid, reason)
        times.append(t_mid)
        poses.append(pose.copy())
        scan_submap.append(active[0].index if active else 0)
        status.append(
            ScanStatus(
                time=t_mid,
                matched=matched,
                reason=reason,
                inlier_ratio=res.inlier_ratio if res is not None else float("nan"),
                rms=res.rms if res is not None else float("nan"),
                degenerate=res.degenerate if res is not None else 0,
                submap=scan_submap[-1],
                weakest_returns=_weakest(res),
            )
        )
        if progress is not None:
            progress(1)
    for sm in active:
        finish(sm)
    active.clear()
    if not poses:
        return Slam2dResult(
            times=np.zeros(0),
            poses=np.zeros((0, 3)),
            poses_odometry=np.zeros((0, 3)),
            status=[],
            loops=[],
            submap_poses=np.zeros((0, 3)),
            submap_poses_odometry=np.zeros((0, 3)),
        )
    odo = np.array(poses)
    sub_odo = np.array([sm.pose for sm in submaps]) if submaps else np.zeros((0, 3))
    sub_cor = np.array(corrected) if corrected else sub_odo
    out = _apply_corrections(odo, sub_odo, sub_cor, np.array([sm.first_scan for sm in submaps]))
    return Slam2dResult(
        times=np.array(times),
        poses=out,
        poses_odometry=odo,
        status=status,
        loops=loops,
        submap_poses=sub_cor,
        submap_poses_odometry=sub_odo,
        loop_candidates=candidates,
        ransac_runs=ransac_runs,
        stationary_scans=stationary,
        odometry_scans=odometry_scans,
    )


def _apply_corrections(odo: F64, sub_odo: F64, sub_cor: F64, first: NDArray[np.int64]) -> F64:
    """Move every scan by its submap's correction ``C = X_cor ∘ X_odo⁻¹`` (map ← odom), blended
    linearly between consecutive submaps so that the trajectory has no steps at their seams."""
    if len(sub_cor) == 0:
        return odo.copy()
    # C_s ∘ x = X_cor ∘ (X_odo⁻¹ ∘ x): as a pose, C_s = X_cor ∘ X_odo⁻¹
    inv_odo = relative_pose(sub_odo, np.zeros_like(sub_odo))
    corr = compose_pose(sub_cor, inv_odo)
    k = np.arange(len(odo), dtype=np.float64)
    if len(corr) == 1:
        c = np.repeat(corr, len(odo), axis=0)
    else:
        f = np.interp(k, first.astype(np.float64), np.arange(len(first), dtype=np.float64))
        i0 = np.clip(np.floor(f).astype(np.int64), 0, len(corr) - 2)
        w = (f - i0)[:, None]
        d = corr[i0 + 1] - corr[i0]
        d[:, 2] = np.mod(d[:, 2] + math.pi, 2 * math.pi) - math.pi
        c = corr[i0] + w * d
    return compose_pose(c, odo)


def _static_beams(
    p: Slam2dParams,
    grid: TsdGrid,
    ranges: F64,
    valid: NDArray[np.bool_],
    angles: F64,
    pred: F64,
    scan: LaserScan,
) -> NDArray[np.bool_]:
    """``valid`` less the returns of small foreground blobs (`foreground_blobs`: people) that
    the map does not confirm as static (cell weight below ``static_min_weight`` at the point,
    placed with the prediction). Falls back to ``valid`` when too few returns would remain."""
    label = foreground_blobs(
        ranges,
        valid,
        scan.angle_increment,
        max_width=p.blob_max_width,
        min_jump=p.blob_min_jump,
        min_beams=p.blob_min_beams,
    )
    blob = np.flatnonzero(valid & (label >= 0))
    if len(blob) == 0:
        return valid
    a = pred[2] + angles[blob]
    xy = pred[:2] + ranges[blob, None] * np.column_stack([np.cos(a), np.sin(a)])
    # a blob is static when most of its points lie on cells that have gathered weight
    seen = (grid.weight_at(xy) >= p.static_min_weight).astype(np.float64)
    lab = label[blob]
    share = np.bincount(lab, seen) / np.bincount(lab)
    moving = np.zeros_like(valid)
    moving[blob] = share[lab] < 0.5
    keep = valid & ~moving
    return keep if keep.sum() >= max(p.min_points, valid.sum() // 2) else valid


def _weakest(res: IcpResult | None) -> float:
    """Smallest eigenvalue of the translational block of ``res.information`` (NaN: none)."""
    if res is None or not np.all(np.isfinite(res.information)):
        return math.nan
    return weakest_direction(res.information)[0]


def _good(p: Slam2dParams, res: IcpResult) -> bool:
    return (
        res.overlap >= p.min_points
        and res.inlier_ratio >= p.min_inlier_ratio
        and res.rms <= p.max_rms
    )


def _register(
    p: Slam2dParams,
    model: ModelScan,
    pts: F64,
    pred: F64,
    rng: np.random.Generator,
    *,
    force_ransac: bool,
) -> IcpResult:
    start = pred
    if force_ransac:
        sub = pts[:: max(1, p.ransac_subsample)]
        scene_map = _rot(sub, float(pred[2])) + pred[:2]
        model_pts = model.points[model.valid][:: max(1, p.ransac_subsample)]
        rr = ransac_2d(
            model_pts,
            scene_map,
            pred[:2],
            model.distances,
            rng,
            iterations=p.ransac_iterations,
            max_translation=p.ransac_max_translation,
            max_rotation=math.radians(p.ransac_max_rotation_deg),
            pair_tolerance=p.ransac_pair_tolerance,
            inlier_distance=p.inlier_distance,
        )
        start = np.array(
            [pred[0] + rr.translation[0], pred[1] + rr.translation[1], pred[2] + rr.angle]
        )
    return icp_point_to_line(
        model,
        pts,
        start,
        prediction=pred,
        iterations=p.icp_iterations,
        max_distance=p.icp_max_distance if not force_ransac else max(p.icp_max_distance, 0.3),
        min_distance=p.icp_min_distance,
        inlier_distance=p.inlier_distance,
        huber=p.icp_huber,
        weak_axis_search=p.icp_weak_axis_search,
        prior_sigma_xy=p.motion_sigma_xy,
        prior_sigma_yaw=math.radians(p.motion_sigma_yaw_deg),
        range_sigma=p.range_sigma,
    )
