"""Submaps and the pose graph over them: the SLAM's back end.

The scans go into overlapping submaps of ``2·submap_scans`` scans: each scan is inserted into
the two youngest, and the older one is the tracking target (as in Cartographer, Hess et al.
2016). A finished submap becomes a pose-graph node, chained to the previous one by the tracked
relative pose; loop closures to older, non-consecutive submaps are searched by distance,
verified by registration and voting (`match_submaps`) and the graph optimised
(`optimise_pose_graph`). At the end every scan follows its submap's correction
(`SubmapGraph.corrected`).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.slam2d.loopclosure import (
    PointMap,
    match_submaps_lost,
    point_map,
    voxel_downsample,
)
from lasermap_cli.slam2d.params import Slam2dParams
from lasermap_cli.slam2d.posegraph import Edge, compose_pose, optimise_pose_graph, relative_pose
from lasermap_cli.slam2d.result import LoopClosure
from lasermap_cli.slam2d.tsd_grid import TsdGrid, integrate_scan

__all__ = ["Submap", "SubmapGraph", "rotate"]

logger = logging.getLogger(__name__)

F64 = NDArray[np.float64]


def rotate(p: F64, yaw: float) -> F64:
    """(N, 2) points rotated by ``yaw`` (rad) about the origin."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.column_stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1]])


def _lost_information(sigma_xy: float, sigma_yaw: float) -> F64:
    """The information of the edge into a submap begun after a lost track: the held pose, as
    uncertain as the sensor may have moved while lost (a loop closure places the submap)."""
    return np.diag([1 / sigma_xy**2, 1 / sigma_xy**2, 1 / sigma_yaw**2])


def _information(sigma_xy: float, sigma_yaw_deg: float) -> F64:
    return np.diag([1 / sigma_xy**2, 1 / sigma_xy**2, 1 / math.radians(sigma_yaw_deg) ** 2])


@dataclass
class Submap:
    """One submap: its TSD grid while active, its point cloud and track once finished."""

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
    # begun after the track was lost: σ (m, rad) of its edge to the last (how far the sensor
    # may have moved while lost); None: tracked
    restart: tuple[float, float] | None = None


class SubmapGraph:
    """The submaps (the two active ones and the finished ones), the pose-graph edges between
    finished submaps, the accepted loops and every finished submap's current pose estimate."""

    def __init__(self, p: Slam2dParams) -> None:
        self.p = p
        self.submaps: list[Submap] = []
        self.active: list[Submap] = []  # the oldest is the tracking target
        self.edges: list[Edge] = []
        self.loops: list[LoopClosure] = []
        self.corrected: list[F64] = []  # map-frame pose of every finished submap
        self.candidates = 0
        # (first submap, restart σ in m and rad) of the last stretch begun after the track was
        # lost, while no loop has tied it to the submaps before it; None: tied (or none lost)
        self.floating: tuple[int, tuple[float, float]] | None = None
        self.info_odo = _information(p.odometry_sigma_xy, p.odometry_sigma_yaw_deg)
        self.info_loop = _information(p.loop_sigma_xy, p.loop_sigma_yaw_deg)

    @property
    def target(self) -> Submap | None:
        """The submap scans are tracked against (None before the first scan is inserted)."""
        return self.active[0] if self.active else None

    def insert(
        self,
        k: int,
        pose: F64,
        angle_min: float,
        angle_increment: float,
        ranges: F64,
        valid: NDArray[np.bool_],
        travelled: float,
        *,
        restart: tuple[float, float] | None = None,
    ) -> None:
        """Insert scan ``k`` (sensor ``pose`` in the odom frame, de-skewed ``ranges``) into the
        active submaps: a new submap starts every ``submap_scans`` scans, and the oldest of
        three is finished (``travelled``, m, widens its loop search). With ``restart`` (the
        track was lost; σ in m and rad of the motion while lost) every active submap is
        finished and a fresh one begun."""
        p = self.p
        if restart is not None:
            self.finish_all(travelled)
            self.active.append(self._new(k, pose))
            self.active[-1].restart = restart
            self.floating = (self.active[-1].index, restart)  # the stretch being tracked now
        elif not self.active or (k - self.active[-1].first_scan) >= p.submap_scans:
            self.active.append(self._new(k, pose))
        if len(self.active) > 2:
            self.finish(self.active.pop(0), travelled)
        integrate_scan(
            [sm.grid for sm in self.active],
            pose[:2],
            float(pose[2]),
            angle_min,
            angle_increment,
            ranges,
            valid,
        )
        for sm in self.active:
            sm.scans += 1
            sm.positions.append(pose[:2].copy())
        sub = np.flatnonzero(valid)[:: max(1, p.ransac_subsample // 2)]
        a = pose[2] + angle_min + angle_increment * sub
        self.active[-1].points.append(
            pose[:2] + ranges[sub, None] * np.column_stack([np.cos(a), np.sin(a)])
        )

    def finish_all(self, travelled: float) -> None:
        """Finish the active submaps (the end of the log)."""
        for sm in self.active:
            self.finish(sm, travelled)
        self.active.clear()

    def _new(self, k: int, pose: F64) -> Submap:
        p = self.p
        sm = Submap(
            index=len(self.submaps),
            first_scan=k,
            pose=pose.copy(),
            grid=TsdGrid(p.cell_size, p.truncation, max_weight=p.max_weight),
        )
        self.submaps.append(sm)
        return sm

    def finish(self, sm: Submap, travelled: float) -> None:
        """Turn ``sm`` into a pose-graph node (its cloud and track in its own frame, its grid
        freed), chained to the previous node, and close loops from it."""
        p = self.p
        pts_odom = np.concatenate(sm.points) if sm.points else np.zeros((0, 2))
        local = rotate(pts_odom - sm.pose[:2], -sm.pose[2])
        local = voxel_downsample(local, p.loop_voxel)
        sm.points = []
        sm.cloud = point_map(local) if len(local) >= 10 else None
        sm.centre = local.mean(axis=0) if len(local) else np.zeros(2)
        track = np.array(sm.positions).reshape(-1, 2)
        sm.track = rotate(track - sm.pose[:2], -sm.pose[2])[:: max(1, len(track) // 50)]
        sm.positions = []
        sm.grid = TsdGrid(p.cell_size, p.truncation)  # free the grid (the final map is rebuilt)
        if sm.index == 0:
            self.corrected.append(sm.pose.copy())
        else:
            prev = self.submaps[sm.index - 1]
            rel = relative_pose(prev.pose, sm.pose)
            info = self.info_odo if sm.restart is None else _lost_information(*sm.restart)
            self.edges.append(Edge(prev.index, sm.index, rel, info))
            self.corrected.append(compose_pose(self.corrected[prev.index], rel))
        if p.loop_closure and sm.cloud is not None and self.close_loops(sm, travelled):
            opt = optimise_pose_graph(np.array(self.corrected), self.edges)
            self.corrected[:] = list(opt)

    def close_loops(self, sm: Submap, travelled: float) -> bool:
        """Verify every older submap (at least ``loop_min_separation`` back) whose track comes
        within the search radius of ``sm``'s; add the accepted ones as robust edges. Returns
        whether any was added."""
        p = self.p
        assert sm.cloud is not None
        me = self.corrected[sm.index]
        my_track = rotate(sm.track, float(me[2])) + me[:2]
        radius = p.loop_search_radius + p.loop_search_growth * travelled
        added = False
        for old in self.submaps[: max(0, sm.index - p.loop_min_separation + 1)]:
            if old.cloud is None:
                continue
            oc = self.corrected[old.index]
            old_track = rotate(old.track, float(oc[2])) + oc[:2]
            # across the restart edge of a lost stretch that no loop has tied to the map again,
            # the pose is known only to that edge's σ (zero: known, the plain registration)
            window = (0.0, 0.0)
            if self.floating is not None and old.index < self.floating[0]:
                window = self.floating[1]
            gap = np.hypot(*(old_track[:, None, :] - my_track[None, :, :]).reshape(-1, 2).T)
            if len(gap) == 0 or gap.min() > radius + window[0]:
                continue
            self.candidates += 1
            guess = relative_pose(self.corrected[old.index], me)
            match = match_submaps_lost(
                old.cloud,
                sm.cloud.points,
                guess,
                window,
                cell_size=p.cell_size,
                truncation=p.truncation,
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
            if not match.accepted:
                continue
            if window[0] > 0 or window[1] > 0:
                self.floating = None  # the lost stretch is tied to the map again
            self.edges.append(
                Edge(
                    old.index,
                    sm.index,
                    match.relative,
                    self._loop_information(match.information),
                    robust=True,
                )
            )
            self.loops.append(
                LoopClosure(old.index, sm.index, match.relative, match.inlier_ratio, match.inliers)
            )
            added = True
        return added

    def _loop_information(self, information: F64) -> F64:
        """The registration's own information shape, scaled so that a fully constrained match
        (normalised eigenvalues ≈ 0.5 per axis) has the configured σ, its yaw capped at the
        configured yaw σ (a congruence keeps it PSD)."""
        info_loop = self.info_loop
        info = information / 0.5 * info_loop[0, 0]
        f = math.sqrt(min(1.0, info_loop[2, 2] / max(info[2, 2], 1e-12)))
        info = np.diag([1.0, 1.0, f]) @ info @ np.diag([1.0, 1.0, f])
        info += 1e-6 * np.eye(3)
        return info

    def corrected_poses(self, poses_odometry: F64) -> tuple[F64, F64, F64]:
        """(scan poses after loop closure, submap poses after, submap poses before)."""
        sub_odo = np.array([sm.pose for sm in self.submaps]) if self.submaps else np.zeros((0, 3))
        sub_cor = np.array(self.corrected) if self.corrected else sub_odo
        first = np.array([sm.first_scan for sm in self.submaps])
        return _apply_corrections(poses_odometry, sub_odo, sub_cor, first), sub_cor, sub_odo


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
