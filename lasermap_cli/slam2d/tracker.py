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
from lasermap_cli.slam2d.correlative import FreeRays, ScoreMap, correlative_search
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
from lasermap_cli.slam2d.submaps import Submap, SubmapGraph, rotate
from lasermap_cli.slam2d.tsd_grid import TsdGrid

__all__ = ["Tracker"]

logger = logging.getLogger(__name__)

F64 = NDArray[np.float64]
_FREE_SCANS = 10  # the last matched scans whose rays carve the search's free space
_STEP_HISTORY = 50  # the last matched steps that size the correlative search's window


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
        self.intervals: list[float] = []  # the last scan intervals (the sensor's rate)
        self.failures = 0  # failed scans since the last match (each doubles the search window)
        self.last_match_time: float | None = None
        self.searches = 0
        self.restarts = 0  # fresh submaps begun after the track was lost
        self.searches_used = 0  # … whose pose was ICP's start
        self._scores: tuple[int, int, ScoreMap] | None = None  # target, its scans, score map
        self.inlier_history: list[float] = []  # inlier ratios of the last accepted matches
        self.steps: list[tuple[float, float]] = []  # |Δxy|, |Δyaw| of the matched steps
        self.free_rays: list[FreeRays] = []  # the last matched scans' rays (free space)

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
            lost = self._lost_for(s.t_mid)
            if lost >= self.p.restart_after_s and s.valid.sum() >= self.p.min_points:
                # lost for good here: map anew from the held pose in a fresh submap, tied to
                # the old ones as loosely as the sensor may have moved; loop closure places it
                p = self.p
                sigma = (
                    max(p.odometry_sigma_xy, p.search_speed * lost),
                    min(math.pi, max(math.radians(p.search_turn_rate_deg) * lost, 1e-3)),
                )
                self.restarts += 1
                self.failures = 0
                self.last_match_time = s.t_mid
                self.integrate(k, s, restart=sigma)
                match = _Match(match.pose, f"{match.reason}; lost: mapping anew from here")
        self.record(s, match)

    # ------------------------------------------------------------------ steps
    def predict(self, t_mid: float) -> tuple[F64, float]:
        """The predicted pose at ``t_mid`` and the time since the last scan (0 for the first):
        the odometry's motion where it covers both times, else constant velocity from the last
        matched pose (none after a gap longer than ``max_prediction_gap`` or four typical scan
        intervals, whichever is longer)."""
        if self.last_time is None:
            return self.pose.copy(), 0.0
        dt = t_mid - self.last_time
        if dt > 0:
            self.intervals.append(dt)
            del self.intervals[:-50]
        odo = self.odometry.motion(self.last_time, t_mid) if self.odometry is not None else None
        if odo is not None:
            self.odometry_scans += 1
            return compose_pose(self.pose, odo), dt
        typical = float(np.median(self.intervals)) if self.intervals else 0.0
        since = t_mid - (self.last_match_time if self.last_match_time is not None else t_mid)
        if max(dt, since) > max(self.p.max_prediction_gap, 4.0 * typical):
            self.vel[:] = 0.0  # a long gap: do not extrapolate the walk blindly
        # after failed scans the pose was held at the last match: predict from there
        return compose_pose(self.pose, self.vel * (since if self.failures else dt)), dt

    def register(self, s: _Scan, pred: F64) -> _Match:
        """The scan's pose: registered against the target submap's model from ``pred``, or
        ``pred`` itself (the first scan; too few returns; an empty model; a failed match)."""
        p = self.p
        target = self.graph.target
        if self.last_time is None or target is None:
            return _Match(pred)
        if s.valid.sum() < p.min_points:
            return self._failed("too few valid returns" if s.valid.any() else "no valid returns")
        if stationary(self.prev_raw, s.ranges, s.valid, p.stationary_range_change):
            # the scene did not change: standing still (a corridor would let ICP wander)
            return _Match(self.pose.copy(), stationary=True)
        model = self._model(s, target.grid, self.last_pose, self.last_ranges)
        if model.count < p.min_points:
            return self._failed("empty model")
        pts = self._scene(s, target.grid, pred)
        start, sigma = pred, self.prediction_sigma(s.t_mid)
        best: IcpResult | None = None  # the best match that passed the check
        last: IcpResult | None = None  # the last registration (the failure's numbers)

        def consider(res: IcpResult) -> bool:
            """Keep ``res`` if it is the best match so far; whether it is confident."""
            nonlocal best, last
            last = res
            if _good(p, res) and (best is None or res.inlier_ratio > best.inlier_ratio):
                best = res
            return _good(p, res) and res.inlier_ratio >= self.expected_inliers()

        confident = False
        if p.correlative != "always":
            confident = consider(self._icp(model, pts, start, pred, sigma))
            if not _good(p, last) and p.ransac == "fallback":  # only a failed match
                confident = consider(self._icp(model, pts, start, pred, sigma, ransac=True))
        doubted = best  # the prediction's match: it passed the check, but is doubted
        if p.correlative != "off" and not confident:
            # the smallest window in which the scan matches well: wider only when it does not
            for xy, yaw in self.search_windows(s.t_mid):
                found = self._search(s, target, pts, pred, sigma, xy, yaw)
                if found is None:
                    trial = self._icp(model, pts, pred, pred, sigma)
                else:
                    self.searches_used += 1
                    trial = self._icp(found[2], pts, found[0], found[0], found[1])
                    if not _near(trial.pose, found[0], found[1]):
                        # ICP left the search's pose: that pose was no basin of the scan (the
                        # true one lies outside this window); the next window decides
                        last = last or trial
                        continue
                    if (
                        p.search_doubt_inliers
                        and doubted is not None
                        and not _better_on(p, model, pts, trial.pose, doubted)
                    ):
                        # on the doubted match's own model, the search's pose explains fewer
                        # scan points: a higher ratio of fewer overlapping points against
                        # another model (e.g. slid sideways in a corridor) does not beat it
                        last = last or trial
                        continue
                if consider(trial):
                    confident = True
                    break
        if best is not None and (confident or not self.failures):
            return _Match(best.pose, registration=best)
        # relocalising (after failed scans) takes only a match as good as the track's were
        assert last is not None
        reason = (
            f"match failed (overlap {last.overlap}, inliers {last.inlier_ratio:.2f}, "
            f"rms {last.rms:.3f} m)"
        )
        return self._failed(reason, last)

    def _lost_for(self, t_mid: float) -> float:
        """Seconds of failed scans up to ``t_mid`` (0 while the track holds)."""
        return self._since_match(t_mid) if self.failures else 0.0

    def _since_match(self, t_mid: float) -> float:
        """Seconds from the last matched scan to ``t_mid`` (0 before the first)."""
        return 0.0 if self.last_match_time is None else max(0.0, t_mid - self.last_match_time)

    def expected_inliers(self) -> float:
        """The inlier ratio below which a match that passes the check is still doubted and
        wider windows are searched for a better one: 0.1 under the median of the last
        accepted matches (0.9 before there are any); the check's own floor is
        ``min_inlier_ratio``. Real sensors (mixed pixels, glass, people) and the simulator
        differ in their typical ratio; the doubt follows the data."""
        if not self.inlier_history:
            return 0.9
        return float(np.median(self.inlier_history)) - 0.1

    def _failed(self, reason: str, res: IcpResult | None = None) -> _Match:
        """A failed scan: the pose is held (a failed match never extrapolates the motion) and
        the next scan searches a window twice as wide."""
        self.failures += 1
        return _Match(self.pose.copy(), reason, res)

    def _icp(
        self,
        model: ModelScan,
        pts: F64,
        start: F64,
        prior: F64,
        sigma: tuple[float, float],
        *,
        ransac: bool = False,
    ) -> IcpResult:
        ransac = ransac or self.p.ransac == "always"
        self.ransac_runs += ransac
        return _register(self.p, model, pts, start, prior, sigma, self.rng, force_ransac=ransac)

    def prediction_sigma(self, t_mid: float) -> tuple[float, float]:
        """σ (m, rad) of the constant-velocity prediction as ICP's prior: ``motion_sigma_xy``
        per scan, or what ``max_acceleration`` can move the sensor off it since the last
        matched scan (½·a·Δt²) when that is more (a slow sensor rate), the yaw σ in
        proportion."""
        p = self.p
        since = self._since_match(t_mid)
        scale = max(1.0, 0.5 * p.max_acceleration * since**2 / p.motion_sigma_xy)
        return p.motion_sigma_xy * scale, math.radians(p.motion_sigma_yaw_deg) * scale

    def search_windows(self, t_mid: float) -> list[tuple[float, float]]:
        """The correlative search's half-windows (m, rad) for a scan at ``t_mid``, tried in
        turn until the scan matches: from about as far as the sensor moved per scan lately
        (1.5 × the 90th percentile of the last matched steps; at least ``search_min_xy``,
        ``search_min_yaw_deg``), doubling up to as far as the sensor can move since the last
        matched scan (``search_speed``, ``search_turn_rate_deg``; doubled per failed scan
        since, at most ``search_max_xy``, ``search_max_yaw_deg``)."""
        p = self.p
        since = self._since_match(t_mid)
        steps = np.array(self.steps[-_STEP_HISTORY:]).reshape(-1, 2)
        xy0, yaw0 = p.search_min_xy, math.radians(p.search_min_yaw_deg)
        if len(steps):
            xy0 = max(xy0, 1.5 * float(np.quantile(steps[:, 0], 0.9)))
            yaw0 = max(yaw0, 1.5 * float(np.quantile(steps[:, 1], 0.9)))
        grow = 2.0 ** min(self.failures, 16)
        xy_max = min(p.search_max_xy, max(p.search_min_xy, p.search_speed * since * grow))
        yaw_max = math.radians(
            min(
                p.search_max_yaw_deg,
                max(p.search_min_yaw_deg, p.search_turn_rate_deg * since * grow),
            )
        )
        xys = _doublings(min(xy0 * grow, xy_max), xy_max)
        yaws = _doublings(min(yaw0 * grow, yaw_max), yaw_max)
        # the translation and the rotation widen apart (a turn on the spot needs no wide
        # translation, whose corridor ambiguity it would let in): by the sum of the doublings
        rungs = sorted(
            ((i, j) for i in range(len(xys)) for j in range(len(yaws))), key=lambda r: (sum(r), r)
        )
        return [(xys[i], yaws[j]) for i, j in rungs]

    def _search(
        self,
        s: _Scan,
        target: Submap,
        pts: F64,
        pred: F64,
        sigma: tuple[float, float],
        xy: float,
        yaw: float,
    ) -> tuple[F64, tuple[float, float], ModelScan] | None:
        """The correlative scan-to-map search around ``pred`` (`correlative_search`, against
        the target's likelihood with the recent scans' free space) over ±``xy`` (m), ±``yaw``
        (rad); when it moves the pose by
        more than its resolution: ICP's start and prior (Hess et al. 2016: ICP refines the
        search's pose locally, σ of its resolution; it cannot slide along a corridor into
        another basin) and the model ray-cast from there. None: keep the prediction."""
        p = self.p
        key = (target.index, target.scans)
        if self._scores is None or self._scores[0] != key[0] or key[1] - self._scores[1] >= 5:
            self._scores = (key[0], key[1], ScoreMap.of_grid(target.grid, free=self.free_rays))
        self.searches += 1
        cs = correlative_search(
            self._scores[2], pts, pred, window_xy=xy, window_yaw=yaw, max_points=p.search_points
        )
        if cs is None:
            return None
        c = p.cell_size
        d_xy = float(np.hypot(*(cs.pose[:2] - pred[:2])))
        d_yaw = abs(float(cs.pose[2] - pred[2]))
        if d_xy <= c and d_yaw <= cs.step:
            return None
        model = self._model(s, target.grid, cs.pose, None)
        if model.count < p.min_points:
            return None
        return (
            cs.pose,
            (max(c, p.motion_sigma_xy), max(cs.step, math.radians(p.motion_sigma_yaw_deg))),
            model,
        )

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
        if match.matched and not match.stationary and self.last_match_time is not None:
            d = match.pose - self.pose
            self.steps.append((float(np.hypot(d[0], d[1])), abs(float(d[2]))))
            del self.steps[:-_STEP_HISTORY]
        if match.matched and match.registration is not None:
            self.inlier_history.append(match.registration.inlier_ratio)
            del self.inlier_history[:-_STEP_HISTORY]
        if match.matched:
            self.failures = 0
            self.last_match_time = s.t_mid
            self.history.append((s.t_mid, match.pose.copy()))
            del self.history[: -p.velocity_window - 1]
            if len(self.history) >= 2 and self.history[-1][0] - self.history[0][0] > 1e-6:
                measured = velocity_between(self.history[0], self.history[-1])
                if p.max_acceleration > 0 and dt > 0:
                    step = p.max_acceleration * dt
                    measured[:2] = self.vel[:2] + np.clip(measured[:2] - self.vel[:2], -step, step)
                self.vel = measured
        elif not match.stationary:
            # lost: the pose is held, rotation is not extrapolated; the next scan searches wider
            self.vel[2] = 0.0
            self.history.clear()
        self.travelled += float(np.hypot(*(match.pose[:2] - self.pose[:2])))
        self.pose = match.pose
        self.last_time = s.t_mid

    def integrate(self, k: int, s: _Scan, *, restart: tuple[float, float] | None = None) -> None:
        """Fuse the matched scan (de-skewed with the velocity) into the active submaps (with
        ``restart``, the σ of the motion while lost: into a fresh one, the others finished);
        it is the next model's hint and origin."""
        scan, valid = s.scan, s.valid
        r_int = s.ranges.copy()
        if self.p.deskew and scan.time_increment != 0 and np.any(self.vel):
            r0 = np.where(valid, s.ranges, 0.0)
            full = np.column_stack([r0 * np.cos(scan.angles), r0 * np.sin(scan.angles)])
            bt = scan.beam_times - s.t_mid
            r_int = np.hypot(*deskew(np.where(valid[:, None], full, 0.0), bt, self.vel).T)
        self.graph.insert(
            k,
            self.pose,
            scan.angle_min,
            scan.angle_increment,
            r_int,
            valid,
            self.travelled,
            restart=restart,
        )
        self.last_ranges = np.where(valid, r_int, np.nan)
        self.last_pose = self.pose.copy()
        if self.p.correlative != "off":
            self.free_rays.append(FreeRays(self.pose.copy(), scan.angles[valid], r_int[valid]))
            del self.free_rays[:-_FREE_SCANS]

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
                max_unmatched_share=self.p.max_unmatched_share,
                lost_min_scans=self.p.lost_min_scans,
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
            correlative_searches=self.searches_used,
            restarts=self.restarts,
            max_unmatched_share=self.p.max_unmatched_share,
            lost_min_scans=self.p.lost_min_scans,
        )

    # ------------------------------------------------------------------ model and scene
    def _model(self, s: _Scan, grid: TsdGrid, at: F64, hints: F64 | None) -> ModelScan:
        """The virtual scan ray-cast from ``grid`` at pose ``at`` (the last matched pose, hinted
        by that scan's ranges; or the correlative search's pose), with the map's normals."""
        p, scan = self.p, s.scan
        if hints is not None and len(hints) != len(s.ranges):
            hints = None
        r_model = raycast(
            grid,
            at[:2],
            float(at[2]),
            scan.angles,
            range_min=scan.range_min,
            range_max=min(scan.range_max, p.model_range),
            hints=hints,
        )
        return model_scan(
            at[:2],
            float(at[2]),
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


def _near(pose: F64, ref: F64, sigma: tuple[float, float]) -> bool:
    """Whether ``pose`` lies within 3 σ of ``ref`` (σ = (m, rad))."""
    d_xy = float(np.hypot(pose[0] - ref[0], pose[1] - ref[1]))
    return d_xy <= 3.0 * sigma[0] and abs(float(pose[2] - ref[2])) <= 3.0 * sigma[1]


def _doublings(start: float, stop: float) -> list[float]:
    """``start``, 2·``start``, … while below ``stop``, then ``stop``."""
    out = [start]
    while out[-1] < stop:
        out.append(min(2.0 * out[-1], stop))
    return out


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


def _inliers(res: IcpResult) -> float:
    """The scene points the registration explains: inlier ratio × overlap."""
    return res.inlier_ratio * res.overlap


def _better_on(p: Slam2dParams, model: ModelScan, pts: F64, pose: F64, than: IcpResult) -> bool:
    """Whether ``pts`` at ``pose`` explain at least as many points of ``model`` (``than``'s
    model: the same points, the same gates) as ``than`` does."""
    return _inliers(_evaluate(p, model, pts, pose)) >= _inliers(than)


def _evaluate(p: Slam2dParams, model: ModelScan, pts: F64, pose: F64) -> IcpResult:
    """The match quality of ``pts`` at ``pose`` against ``model`` (no iteration)."""
    return icp_point_to_line(
        model,
        pts,
        pose,
        prediction=pose,
        iterations=0,
        max_distance=p.icp_max_distance,
        min_distance=p.icp_min_distance,
        inlier_distance=p.inlier_distance,
        huber=p.icp_huber,
        weak_axis_search=0.0,
        range_sigma=p.range_sigma,
    )


def _good(p: Slam2dParams, res: IcpResult | None) -> bool:
    """The match check: enough overlap, inliers and a small RMS."""
    return (
        res is not None
        and res.overlap >= p.min_points
        and res.inlier_ratio >= p.min_inlier_ratio
        and res.rms <= p.max_rms
    )


def _register(
    p: Slam2dParams,
    model: ModelScan,
    pts: F64,
    start: F64,
    pred: F64,
    sigma: tuple[float, float],
    rng: np.random.Generator,
    *,
    force_ransac: bool,
) -> IcpResult:
    """ICP from ``start`` (after a RANSAC pre-registration around it with ``force_ransac``)
    with the prediction ``pred`` as a prior of σ ``sigma`` (m, rad)."""
    if force_ransac:
        pred_r = start
        sub = pts[:: max(1, p.ransac_subsample)]
        scene_map = rotate(sub, float(pred_r[2])) + pred_r[:2]
        model_pts = model.points[model.valid][:: max(1, p.ransac_subsample)]
        rr = ransac_2d(
            model_pts,
            scene_map,
            pred_r[:2],
            model.distances,
            rng,
            iterations=p.ransac_iterations,
            max_translation=p.ransac_max_translation,
            max_rotation=math.radians(p.ransac_max_rotation_deg),
            pair_tolerance=p.ransac_pair_tolerance,
            inlier_distance=p.inlier_distance,
        )
        start = np.array(
            [pred_r[0] + rr.translation[0], pred_r[1] + rr.translation[1], pred_r[2] + rr.angle]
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
        prior_sigma_xy=sigma[0],
        prior_sigma_yaw=sigma[1],
        range_sigma=p.range_sigma,
    )
