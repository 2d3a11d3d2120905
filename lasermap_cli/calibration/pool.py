"""What calibration looks at: a random pool of the 3D sensor's points, and the problems built
from it — the mount (`scanner_problem`), and for an actuated lidar the laser's link on the part
the motor turns (`laser_link_problem`) and the motor's axis when nobody gave it
(`detect_axis`)."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.calibration.calibrate import (
    IntArray,
    MountProblem,
    map_points,
    mount_entropy,
    scanner_problem,
)
from lasermap_cli.calibration.entropy import select_queries
from lasermap_cli.geometry.gating import Gating
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.logs import Log
from lasermap_cli.io.scanner_stream import scanner_batches
from lasermap_cli.io.sensors import JointMotion, ResolvedScanner
from lasermap_cli.unwind import PoseGrid, to_mount_frame

__all__ = [
    "AXIS_CANDIDATES",
    "Pool",
    "detect_axis",
    "laser_link_problem",
    "mount_problem",
    "sample_pool",
]

logger = logging.getLogger(__name__)

F64 = NDArray[np.float64]
#: the motor axes tried when neither the rig nor the tf says (the mount frame's, both senses)
AXIS_CANDIDATES: tuple[tuple[float, float, float], ...] = (
    (1.0, 0.0, 0.0),
    (-1.0, 0.0, 0.0),
    (0.0, 1.0, 0.0),
    (0.0, -1.0, 0.0),
    (0.0, 0.0, 1.0),
    (0.0, 0.0, -1.0),
)
#: a candidate axis closer than this cosine to the scan plane's normal cannot sweep the plane
SWEEP_COS = math.cos(math.radians(45.0))


@dataclass(frozen=True)
class Pool:
    """Gated points of the 3D sensor in its own frame (the laser's for an actuated lidar) with
    their times (the sensor's time offset added), inside the trajectory's span."""

    xyz: F64
    times: F64

    def __len__(self) -> int:
        return len(self.times)


def sample_pool(
    log: Log,
    scanner: ResolvedScanner,
    gating: Gating,
    span: tuple[float, float],
    pool_points: int,
    seed: int,
) -> Pool:
    """A random subset of about ``pool_points`` of the sensor's gated points within ``span``
    (s) and, for an actuated lidar, the motor's samples."""
    rng = np.random.default_rng(seed)
    xyz_parts: list[F64] = []
    time_parts: list[F64] = []
    rate: float | None = None
    seen_points = seen_slices = 0
    lo, hi = span
    if scanner.motion is not None:
        lo, hi = max(lo, scanner.motion.start), min(hi, scanner.motion.end)
    for batch in scanner_batches(log, scanner, gating):
        seen_points += batch.points_in
        seen_slices += batch.slices
        if rate is None:
            per_slice = seen_points / max(seen_slices, 1)
            rate = min(1.0, pool_points / max(per_slice * scanner.messages, 1.0))
        keep = (batch.time >= lo) & (batch.time <= hi)
        if rate < 1.0:
            keep &= rng.random(len(batch)) < rate
        xyz_parts.append(batch.xyz[keep])
        time_parts.append(batch.time[keep])
    if not xyz_parts:
        return Pool(np.zeros((0, 3)), np.zeros(0))
    return Pool(np.concatenate(xyz_parts), np.concatenate(time_parts))


def mount_problem(
    pool: Pool,
    scanner: ResolvedScanner,
    trajectory: Trajectory,
    *,
    time_margin: float = 0.0,
) -> MountProblem:
    """The mount's problem: ``x = T_map_base(t + δ) · T_base_mount · q``, ``q`` the pool in the
    mount frame (through the motor for an actuated lidar)."""
    q, covered = to_mount_frame(scanner, pool.xyz, pool.times)
    return scanner_problem(
        q[covered], pool.times[covered], trajectory, scanner.T_base_mount, time_margin=time_margin
    )


def laser_link_problem(
    pool: Pool,
    scanner: ResolvedScanner,
    trajectory: Trajectory,
    *,
    grid_dt: float = 0.002,
    time_margin: float = 0.0,
) -> MountProblem:
    """The actuated laser's link on the moving part as the unknown:
    ``x = T_map_base(t + δ) · T_base_mount · M(t) · T_moving_laser · p`` with the mount fixed
    (at ``scanner``'s) and ``M(t)`` the motor at the point's own time."""
    assert scanner.motion is not None and scanner.T_moving_laser is not None
    grid = PoseGrid.from_trajectory(trajectory, T_right=scanner.T_base_mount, dt=grid_dt)
    times = pool.times
    keep = (times >= grid.start + time_margin) & (times <= grid.end - time_margin)
    keep &= (times >= scanner.motion.start) & (times <= scanner.motion.end)
    p = np.ascontiguousarray(pool.xyz[keep])
    t = times[keep]
    motor = np.empty((len(t), 4, 4))
    block = 65536
    for a in range(0, len(t), block):
        motor[a : a + block] = scanner.motion.matrices(t[a : a + block])
    R_m = np.ascontiguousarray(motor[:, :3, :3].reshape(-1, 9).T)  # (9, n) row-major
    t_m = np.ascontiguousarray(motor[:, :3, 3].T)  # (3, n)
    del motor

    def outer(idx: IntArray, shift: float) -> tuple[F64, F64]:
        g = grid.blended_components(np.clip(t[idx] + shift, grid.start, grid.end))
        M = np.empty((9, len(idx)))
        c = np.empty((3, len(idx)))
        Rm, tm = R_m[:, idx], t_m[:, idx]
        for r in range(3):
            for col in range(3):
                M[3 * r + col] = (
                    g[3 * r] * Rm[col] + g[3 * r + 1] * Rm[3 + col] + g[3 * r + 2] * Rm[6 + col]
                )
            c[r] = g[3 * r] * tm[0] + g[3 * r + 1] * tm[1] + g[3 * r + 2] * tm[2] + g[9 + r]
        return M, c

    return MountProblem(p, t, scanner.T_moving_laser, outer, (grid.start, grid.end))


def detect_axis(
    pool: Pool,
    scanner: ResolvedScanner,
    trajectory: Trajectory,
    *,
    sigma: float,
    query_voxel: float,
    max_queries: int,
    min_dt: float,
    seed: int,
) -> tuple[ResolvedScanner, dict[str, float]]:
    """The motor axis (of a JointState motion nobody gave an axis for) whose cloud has the
    lowest entropy at the coarse ``sigma``, among `AXIS_CANDIDATES`; the scanner with it, and
    the entropy of each candidate (for the report).

    An axis along the scan plane's normal only turns the scan within its own plane: its cloud is
    one flat disc, of low entropy for the wrong reason, and no motor built to scan in 3D turns
    that way; such candidates are not tried.
    """
    motion = scanner.motion
    assert isinstance(motion, JointMotion)
    T = np.eye(4) if scanner.T_moving_laser is None else scanner.T_moving_laser
    normal = T[:3, :3] @ np.array([0.0, 0.0, 1.0])  # the scan plane's normal, moving frame
    sweeping = [a for a in AXIS_CANDIDATES if abs(float(np.dot(a, normal))) < SWEEP_COS]
    scores: dict[str, float] = {}
    best: tuple[float, ResolvedScanner] | None = None
    for axis in sweeping:
        candidate = replace(scanner, motion=motion.with_axis(axis), axis_known=True)
        problem = mount_problem(pool, candidate, trajectory)
        rng = np.random.default_rng(seed)
        queries = select_queries(map_points(problem, {}), query_voxel, max_queries, rng)
        h = mount_entropy(problem, {}, queries, sigma=sigma, min_dt=min_dt, seed=seed)
        scores[_axis_name(axis)] = round(float(h), 6)
        if best is None or h < best[0]:
            best = (h, candidate)
    assert best is not None
    chosen = best[1]
    assert isinstance(chosen.motion, JointMotion)
    logger.info(
        "calibrate: the motor's axis is %s of %s",
        _axis_name(chosen.motion.axis),
        scanner.mount.frame,
    )
    return chosen, scores


def _axis_name(axis: tuple[float, float, float]) -> str:
    names = ("x", "y", "z")
    k = int(np.argmax(np.abs(axis)))
    return ("+" if axis[k] > 0 else "-") + names[k]
