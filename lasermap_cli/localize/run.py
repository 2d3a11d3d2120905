"""`localize`: Monte Carlo localisation of a second walk in a surfel map (paper 004, §4).

    lmap = localization_map(surfels, base_z=1.3, profiler_z=0.08, model="3d")
    result = localize(observations, lmap, MclParams(), start=(x, y, yaw))  # or start=None

Each `Observation` carries the odometry pose at its time (wheel odometry or scan-to-scan
tracking: only increments are used) and the measurements gathered since the previous one, in
base_link at the observation's time. An update predicts with the odometry increment, weighs
with the chosen model, records the weighted mean and the spread, and resamples.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.localize.filter import RECOVERY_RATIO, MclParams, ParticleFilter
from lasermap_cli.localize.maps import (
    DistanceField,
    MapParams,
    SurfelLookup,
    build_distance_field,
    build_surfel_lookup,
    floor_positions,
)
from lasermap_cli.localize.models import loglik_2d, loglik_3d
from lasermap_cli.surfels import SurfelMap

__all__ = [
    "LocalizationMap",
    "LocalizationResult",
    "Observation",
    "localization_map",
    "localize",
    "odometry_increment",
    "pose_errors",
]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class Observation:
    """One measurement update: its time (s), the odometry pose (x, y, yaw) of base_link in the
    odometry frame then, and the measurements in base_link: scanner points (M, 3) for the 3D
    model, profiler end points (M, 2 or 3) for the 2D model."""

    time: float
    odometry: F64
    points: F64


@dataclass(frozen=True)
class LocalizationMap:
    """The precomputed lookups of one model, the floor positions for global starts and
    recovery, and base_link's height in the map frame (m)."""

    model: str
    base_z: float
    lookup: SurfelLookup | None
    field: DistanceField | None
    positions: F64
    voxel_size: float


@dataclass(frozen=True)
class LocalizationResult:
    """Per update: time, estimated pose (x, y, yaw), xy and yaw spread, wall time (ms) and
    particle count; how often recovery restarted the filter."""

    times: F64
    poses: F64
    spread: F64
    yaw_spread: F64
    update_ms: F64
    particles: NDArray[np.int64]
    recoveries: int

    def __len__(self) -> int:
        return len(self.times)


def localization_map(
    surfels: SurfelMap,
    *,
    base_z: float,
    profiler_z: float,
    model: str,
    params: MapParams = MapParams(),
) -> LocalizationMap:
    """The lookups ``model`` needs from ``surfels``; ``profiler_z`` is the profiler's height
    above base_link (the 2D field's slice, and the walls that bound the standing positions)."""
    if model not in ("3d", "2d"):
        raise ValueError(f"unknown model {model!r} (known: 3d, 2d)")
    field = build_distance_field(surfels, base_z + profiler_z, params)
    lookup = build_surfel_lookup(surfels, params) if model == "3d" else None
    return LocalizationMap(
        model=model,
        base_z=float(base_z),
        lookup=lookup,
        field=field if model == "2d" else None,
        positions=floor_positions(surfels, base_z, field, params),
        voxel_size=surfels.voxel_size,
    )


def odometry_increment(a: F64, b: F64) -> F64:
    """(dx, dy, dyaw) from planar pose ``a`` to ``b``, in the frame of ``a``."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    dyaw = (b[2] - a[2] + math.pi) % (2.0 * math.pi) - math.pi
    return np.array([c * dx + s * dy, -s * dx + c * dy, dyaw])


def localize(
    observations: Iterable[Observation],
    lmap: LocalizationMap,
    params: MclParams = MclParams(),
    *,
    start: tuple[float, float, float] | None = None,
    progress: Callable[[int], None] | None = None,
) -> LocalizationResult:
    """Track base_link from ``start`` (x, y, yaw in the map), or localise globally from
    particles spread over the floor when ``start`` is None."""
    rng = np.random.default_rng(params.seed)
    if params.recovery_ratio is None:
        params = replace(params, recovery_ratio=RECOVERY_RATIO[lmap.model])
    pf = ParticleFilter(params, rng)
    jitter = 0.5 * lmap.voxel_size
    if start is None:
        if len(lmap.positions) == 0:
            raise ValueError("the surfel map shows no floor to start a global localisation on")
        pf.start_anywhere(lmap.positions, jitter)
    else:
        pf.start_at(np.asarray(start, np.float64))
    recover = lmap.positions if params.recovery else None
    times, poses, spreads, yaw_spreads, wall, counts = [], [], [], [], [], []
    previous: F64 | None = None
    for obs in observations:
        t0 = time.perf_counter()
        if previous is not None:
            pf.predict(odometry_increment(previous, obs.odometry))
        previous = np.asarray(obs.odometry, np.float64)
        points = _subset(obs.points, lmap.model, params, rng)
        if len(points):
            scale = params.global_sigma_scale if pf.global_mode else 1.0
            pf.weigh(_loglik(pf.particles, points, lmap, params, scale), len(points))
        pose, spread, yaw_spread = pf.estimate()
        count = len(pf)
        if len(points):
            pf.resample(recover, jitter, spread)
        wall.append((time.perf_counter() - t0) * 1e3)
        times.append(obs.time)
        poses.append(pose)
        spreads.append(spread)
        yaw_spreads.append(yaw_spread)
        counts.append(count)
        if progress is not None:
            progress(1)
    return LocalizationResult(
        times=np.asarray(times, np.float64),
        poses=np.asarray(poses, np.float64).reshape(-1, 3),
        spread=np.asarray(spreads, np.float64),
        yaw_spread=np.asarray(yaw_spreads, np.float64),
        update_ms=np.asarray(wall, np.float64),
        particles=np.asarray(counts, np.int64),
        recoveries=pf.recoveries,
    )


def _subset(points: F64, model: str, params: MclParams, rng: np.random.Generator) -> F64:
    """At most ``max_points_3d`` random scanner points, or ``max_beams_2d`` evenly spaced
    profiler end points."""
    if model == "3d":
        if len(points) > params.max_points_3d:
            return points[np.sort(rng.choice(len(points), params.max_points_3d, replace=False))]
        return points
    if len(points) > params.max_beams_2d:
        keep = np.linspace(0, len(points) - 1, params.max_beams_2d).round().astype(np.int64)
        return points[keep]
    return points


def pose_errors(result: LocalizationResult, reference: Trajectory) -> tuple[F64, F64]:
    """Per update: the xy distance (m) and the absolute yaw difference (rad) of the estimate
    from ``reference`` (base_link in the same map frame) at the update's time."""
    T = reference.interpolate_matrices(result.times)
    xy = np.hypot(result.poses[:, 0] - T[:, 0, 3], result.poses[:, 1] - T[:, 1, 3])
    yaw_ref = np.arctan2(T[:, 1, 0], T[:, 0, 0])
    yaw = np.abs((result.poses[:, 2] - yaw_ref + np.pi) % (2.0 * np.pi) - np.pi)
    return xy, yaw


def _loglik(
    particles: F64, points: F64, lmap: LocalizationMap, params: MclParams, scale: float
) -> F64:
    if lmap.model == "3d":
        assert lmap.lookup is not None
        return loglik_3d(
            particles,
            points,
            lmap.base_z,
            lmap.lookup,
            params.sigma_3d * scale,
            params.alpha_hit,
            params.alpha_rand,
        )
    assert lmap.field is not None
    return loglik_2d(
        particles, points, lmap.field, params.sigma_2d * scale, params.alpha_hit, params.alpha_rand
    )
