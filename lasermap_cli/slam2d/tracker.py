"""The SLAM's front end: track the profiler scan by scan against the active submap.

`Tracker.track` takes one scan through the steps of the reference system (a TSD-grid SLAM
without IMU or odometry; Nüchter et al. 2015, §3):

1. `Tracker.predict` — the sensor pose with constant velocity (``v`` from the last tracked
   scans), or with the log's wheel odometry where it has one;
2. `Tracker.register` — ray-cast a virtual scan from the target submap's TSD grid at the last
   pose (the model, `raycast` + `model_scan`), pre-register with RANSAC (`ransac_2d`; by
   default only when ICP from the prediction fails the check) and refine with point-to-line
   ICP (`icp_point_to_line`, the prediction as a prior); the scene is de-skewed with ``v``
   and small foreground blobs (people) the map does not confirm are left out;
3. the match check (overlap, inlier ratio, RMS): a failed scan keeps the prediction and is
   reported;
4. `Tracker.accept` — the new pose, the velocity from the tracked motion (its change bounded
   by ``max_acceleration``);
5. `Tracker.integrate` — a matched scan goes into the active submaps (`SubmapGraph.insert`).

`Tracker.result` finishes the submaps, closes the last loops and applies the corrections.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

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
from lasermap_cli.slam2d.motion import deskew, stationary, velocity_between
from lasermap_cli.slam2d.odometry import ProfilerOdometry
from lasermap_cli.slam2d.params import Slam2dParams
from lasermap_cli.slam2d.posegraph import compose_pose
from lasermap_cli.slam2d.ransac import ransac_2d
from lasermap_cli.slam2d.raycast import raycast
from lasermap_cli.slam2d.result import ScanStatus, Slam2dResult
from lasermap_cli.slam2d.submaps import SubmapGraph, rotate
from lasermap_cli.slam2d.tsd_grid import TsdGrid

__all__ = ["Tracker"]

logger = logging.getLogger(__name__)

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class _Scan:
    """One scan as the tracker reads it: mid time, ranges as float64 and the usable returns."""

    scan: LaserScan
    t_mid: float
    ranges: F64
    valid: NDArray[np.bool_]

    @classmethod
    def of(cls, k: int, scan: LaserScan, model_range: float) -> _Scan:
        n = len(scan.ranges)
        if scan.angle_increment <= 0:
            raise ValueError(
                f"scan {k}: angle_increment {scan.angle_increment} is not positive "
                "(the log decoder turns clockwise scans around; build LaserScans the same way)"
            )
        ranges = np.asarray(scan.ranges, np.float64)
        return cls(
            scan=scan,
            t_mid=scan.stamp + scan.time_increment * (n - 1) / 2.0,
            ranges=ranges,
            valid=scan.valid & (ranges <= model_range),
        )


@dataclass(frozen=True)
class _Match:
    """The outcome of `Tracker.register`: the scan's pose, why it failed ("" when matched),
    the registration (None when none ran) and whether the sensor stood still."""

    pose: F64
    reason: str = ""
    registration: IcpResult | None = None
    stationary: bool = False

    @property
    def matched(self) -> bool:
        return self.reason == ""


class Tracker:
    """The tracking state: pose, velocity, the last matched scans and the submaps."""

    def __init__(
        self,
        p: Slam2dParams,
        initial_pose: F64 | None = None,
        odometry: ProfilerOdometry | None = None,
    ) -> None:
        self.p = p
        self.odometry = odometry
        self.rng = np.random.default_rng(p.seed)
        self.pose = (
            np.zeros(3) if initial_pose is None else np.asarray(initial_pose, np.float64).copy()
        )
        self.vel = np.zeros(3)  # (vx, vy, ω) in the sensor frame
        self.last_time: float | None = None
        self.last_ranges: F64 | None = None  # the last matched scan's (de-skewed) ranges
        self.last_pose = self.pose.copy()  # … and its pose: where the model is ray-cast from
        self.history: list[tuple[float, F64]] = []  # (time, pose) of the last matched scans
        self.prev_raw: F64 | None = None  # the previous scan's ranges (NaN: no return)
        self.travelled = 0.0
        self.graph = SubmapGraph(p)
        self.times: list[float] = []
        self.poses: list[F64] = []
        self.status: list[ScanStatus] = []
        self.stationary_scans = 0
        self.ransac_runs = 0
        self.odometry_scans = 0

    def track(self, k: int, scan: LaserScan) -> None:
        """Take scan ``k`` through prediction, registration, acceptance and integration."""
        s = _Scan.of(k, scan, self.p.model_range)
        pred, dt = self.predict(s.t_mid)
        match = self.register(s, pred)
        self.accept(s, match, dt)
        if match.matched:
            self.integrate(k, s)
        else:
            logger.debug("scan %d at %.3f s: %s", k, s.t_mid, match.reason)
        self.record(s, match)

    # ------------------------------------------------------------------ steps
    def predict(self, t_mid: float) -> tuple[F64, float]:
        """The predicted pose at ``t_mid`` and the time since the last scan (0 for the first):
        the odometry's motion where it covers both times, else constant velocity (none after a
        gap longer than ``max_prediction_gap``)."""
        if self.last_time is None:
            return self.pose.copy(), 0.0
        dt = t_mid - self.last_time
        odo = self.odometry.motion(self.last_time, t_mid) if self.odometry is not None else None
        if odo is not None:
            self.odometry_scans += 1
            return compose_pose(self.pose, odo), dt
        if dt > self.p.max_prediction_gap:
            self.vel[:] = 0.0  # a long gap: do not extrapolate the walk blindly
        return compose_pose(self.pose, self.vel * dt), dt

    def register(self, s: _Scan, pred: F64) -> _Match:
        """The scan's pose: registered against the target submap's model from ``pred``, or
        ``pred`` itself (the first scan; too few returns; an empty model; a failed match)."""
        p = self.p
        target = self.graph.target
        if self.last_time is None or target is None:
            return _Match(pred)
        if s.valid.sum() < p.min_points:
            return _Match(pred, "too few valid returns" if s.valid.any() else "no valid returns")
        if stationary(self.prev_raw, s.ranges, s.valid, p.stationary_range_change):
            # the scene did not change: standing still (a corridor would let ICP wander)
            return _Match(self.pose.copy(), stationary=True)
        model = self._model(s, target.grid)
        if model.count < p.min_points:
            return _Match(pred, "empty model")
        pts = self._scene(s, target.grid, pred)
        res = _register(p, model, pts, pred, self.rng, force_ransac=p.ransac == "always")
        self.ransac_runs += p.ransac == "always"
        if not _good(p, res) and p.ransac == "fallback":
            res = _register(p, model, pts, pred, self.rng, force_ransac=True)
            self.ransac_runs += 1
        if _good(p, res):
            return _Match(res.pose, registration=res)
        reason = (
            f"match failed (overlap {res.overlap}, inliers {res.inlier_ratio:.2f}, "
            f"rms {res.rms:.3f} m)"
        )
        return _Match(pred, reason, res)

    def accept(self, s: _Scan, match: _Match, dt: float) -> None:
        """Move to the scan's pose; a matched scan updates the velocity from the tracked motion
        (its translational change bounded by ``max_acceleration``·dt: along a direction that a
        few far returns observe, ICP's pulls cannot accumulate into a runaway)."""
        p = self.p
        self.prev_raw = np.where(s.valid, s.ranges, np.nan)
        if match.stationary:
            self.vel = np.zeros(3)
            self.history.clear()
            self.stationary_scans += 1
        if match.matched:
            self.history.append((s.t_mid, match.pose.copy()))
            del self.history[: -p.velocity_window - 1]
            if len(self.history) >= 2 and self.history[-1][0] - self.history[0][0] > 1e-6:
                measured = velocity_between(self.history[0], self.history[-1])
                if p.max_acceleration > 0 and dt > 0:
                    step = p.max_acceleration * dt
                    measured[:2] = self.vel[:2] + np.clip(measured[:2] - self.vel[:2], -step, step)
                self.vel = measured
        elif len(self.history) and s.t_mid - self.history[-1][0] > p.max_prediction_gap:
            self.history.clear()
        self.travelled += float(np.hypot(*(match.pose[:2] - self.pose[:2])))
        self.pose = match.pose
        self.last_time = s.t_mid

    def integrate(self, k: int, s: _Scan) -> None:
        """Fuse the matched scan (de-skewed with the velocity) into the active submaps; it is
        the next model's hint and origin."""
        scan, valid = s.scan, s.valid
        r_int = s.ranges.copy()
        if self.p.deskew and scan.time_increment != 0 and np.any(self.vel):
            r0 = np.where(valid, s.ranges, 0.0)
            full = np.column_stack([r0 * np.cos(scan.angles), r0 * np.sin(scan.angles)])
            bt = scan.beam_times - s.t_mid
            r_int = np.hypot(*deskew(np.where(valid[:, None], full, 0.0), bt, self.vel).T)
        self.graph.insert(
            k, self.pose, scan.angle_min, scan.angle_increment, r_int, valid, self.travelled
        )
        self.last_ranges = np.where(valid, r_int, np.nan)
        self.last_pose = self.pose.copy()

    def record(self, s: _Scan, match: _Match) -> None:
        """Keep the scan's time, pose and status."""
        res = match.registration
        target = self.graph.target
        self.times.append(s.t_mid)
        self.poses.append(self.pose.copy())
        self.status.append(
            ScanStatus(
                time=s.t_mid,
                matched=match.matched,
                reason=match.reason,
                inlier_ratio=res.inlier_ratio if res is not None else float("nan"),
                rms=res.rms if res is not None else float("nan"),
                degenerate=res.degenerate if res is not None else 0,
                submap=target.index if target is not None else 0,
                weakest_returns=_weakest(res),
            )
        )

    def result(self) -> Slam2dResult:
        """Finish the submaps (their last loops) and move every scan by its submap's
        correction."""
        self.graph.finish_all(self.travelled)
        if not self.poses:
            return Slam2dResult(
                times=np.zeros(0),
                poses=np.zeros((0, 3)),
                poses_odometry=np.zeros((0, 3)),
                status=[],
                loops=[],
                submap_poses=np.zeros((0, 3)),
                submap_poses_odometry=np.zeros((0, 3)),
            )
        odo = np.array(self.poses)
        poses, sub_cor, sub_odo = self.graph.corrected_poses(odo)
        return Slam2dResult(
            times=np.array(self.times),
            poses=poses,
            poses_odometry=odo,
            status=self.status,
            loops=self.graph.loops,
            submap_poses=sub_cor,
            submap_poses_odometry=sub_odo,
            loop_candidates=self.graph.candidates,
            ransac_runs=self.ransac_runs,
            stationary_scans=self.stationary_scans,
            odometry_scans=self.odometry_scans,
        )

    # ------------------------------------------------------------------ model and scene
    def _model(self, s: _Scan, grid: TsdGrid) -> ModelScan:
        """The virtual scan ray-cast from ``grid`` at the last matched pose (hinted by that
        scan's ranges), with the map's normals."""
        p, scan = self.p, s.scan
        hints = self.last_ranges
        if hints is not None and len(hints) != len(s.ranges):
            hints = None
        r_model = raycast(
            grid,
            self.last_pose[:2],
            float(self.last_pose[2]),
            scan.angles,
            range_min=scan.range_min,
            range_max=min(scan.range_max, p.model_range),
            hints=hints,
        )
        return model_scan(
            self.last_pose[:2],
            float(self.last_pose[2]),
            scan.angle_min,
            scan.angle_increment,
            r_model,
            gradient=grid.gradient if p.map_normals else None,
            min_incidence_cos=math.cos(math.radians(p.max_incidence_deg)),
        )

    def _scene(self, s: _Scan, grid: TsdGrid, pred: F64) -> F64:
        """The scan's points to match (sensor frame): people left out, de-skewed with ``v``."""
        p, scan = self.p, s.scan
        use = s.valid
        if p.dynamic_rejection:
            use = _static_beams(p, grid, s.ranges, s.valid, scan.angles, pred, scan)
        rv = s.ranges[use]
        angles = scan.angles[use]
        pts = np.column_stack([rv * np.cos(angles), rv * np.sin(angles)])
        if p.deskew and scan.time_increment != 0:
            pts = deskew(pts, scan.beam_times[use] - s.t_mid, self.vel)
        return pts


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
    """The match check: enough overlap, inliers and a small RMS."""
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
    """ICP from ``pred`` (after a RANSAC pre-registration with ``force_ransac``)."""
    start = pred
    if force_ransac:
        sub = pts[:: max(1, p.ransac_subsample)]
        scene_map = rotate(sub, float(pred[2])) + pred[:2]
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
