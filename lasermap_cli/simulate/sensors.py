"""Sensor models: the 2D profiler, the self-rotating 3D scanner, the actuated 2D lidar, and
the ground-truth occupancy grid from noise-free profiler beams.

Every beam is cast at its own time: the carrier pose is interpolated (Slerp + linear) from the
dense ground-truth trajectory at the beam's time, so the data and gt_trajectory agree exactly.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.grids import OccupancyGrid
from lasermap_cli.io.records import JointStateSample, LaserScan, PointSlice
from lasermap_cli.simulate.scene import MATERIAL_REFLECTIVITY, Hits, Scene

__all__ = [
    "ActuatedModel",
    "Imperfections",
    "OccupancyCounter",
    "ProfilerModel",
    "ScannerModel",
    "scanner_azimuth",
    "simulate_actuated",
    "simulate_profiler",
    "simulate_scanner",
]

F64 = NDArray[np.float64]
Progress = Callable[[int], None] | None


@dataclass(frozen=True)
class Imperfections:
    """Random dropouts (no return) and spurious short returns, as fractions of the beams."""

    dropout: float = 0.01
    outliers: float = 0.001


@dataclass(frozen=True)
class ProfilerModel:
    """A horizontal 2D profiler (SICK LMS100-like): beams in the sensor's xy plane."""

    frame: str
    rate: float
    beams: int
    fov: float  # rad
    range_min: float
    range_max: float
    noise: float

    @property
    def angle_increment(self) -> float:
        return self.fov / (self.beams - 1)

    @property
    def time_increment(self) -> float:
        """The mirror turns a full circle per scan: time per angular step."""
        return (1.0 / self.rate) * self.angle_increment / (2.0 * np.pi)


@dataclass(frozen=True)
class ScannerModel:
    """A self-rotating line scanner (Riegl VZ-400-like): a vertical fan of ``beams`` per line,
    on a head oscillating in azimuth (triangle wave) over ``sweep`` around +x."""

    frame: str
    slice_rate: float
    beams: int
    elevation_min: float  # rad
    elevation_max: float
    period: float
    sweep: float  # rad
    range_max: float
    noise: float


@dataclass(frozen=True)
class ActuatedModel:
    """A 2D lidar spun about the x axis of its mount: ``T_mount_laser = Rx(θ) · T_moving_laser``."""

    frame: str  # the rotating laser frame, e.g. tilt_laser
    rate: float
    beams: int
    fov: float
    spin_hz: float
    joint_rate: float
    joint: str
    range_min: float
    range_max: float
    noise: float

    @property
    def angle_increment(self) -> float:
        return self.fov / (self.beams - 1)

    @property
    def time_increment(self) -> float:
        return (1.0 / self.rate) * self.angle_increment / (2.0 * np.pi)


class _Poser:
    """Carrier poses at arbitrary times: one Slerp over the dense trajectory."""

    def __init__(self, trajectory: Trajectory) -> None:
        self.trajectory = trajectory
        self.slerp = Slerp(trajectory.times, trajectory.rotations)

    def world_rays(
        self, times: F64, T_base_sensor: NDArray[np.float64], dirs_sensor: F64
    ) -> tuple[F64, F64]:
        """Ray origins and unit directions in the world for sensor-frame directions at times."""
        t = np.clip(times, self.trajectory.times[0], self.trajectory.times[-1])
        rot = self.slerp(t)
        pos = np.column_stack(
            [
                np.interp(t, self.trajectory.times, self.trajectory.translations[:, i])
                for i in range(3)
            ]
        )
        origins = pos + rot.apply(np.tile(T_base_sensor[:3, 3], (len(t), 1)))
        dirs = rot.apply(dirs_sensor @ T_base_sensor[:3, :3].T)
        return origins, dirs

    def world_vectors(
        self, times: F64, T_base_sensor: NDArray[np.float64], vectors_sensor: F64
    ) -> F64:
        """Sensor-frame vectors (no translation) in the world at ``times``."""
        t = np.clip(times, self.trajectory.times[0], self.trajectory.times[-1])
        out: F64 = self.slerp(t).apply(vectors_sensor @ T_base_sensor[:3, :3].T)
        return out


def _corrupt(
    true_range: F64,
    hit: NDArray[np.bool_],
    noise: float,
    imp: Imperfections,
    rng: np.random.Generator,
) -> tuple[F64, NDArray[np.bool_]]:
    """Noisy ranges; returns (ranges with NaN for dropouts, kept-mask of returned beams)."""
    n = len(true_range)
    r = true_range + rng.normal(0.0, noise, n)
    drop = rng.random(n) < imp.dropout
    outlier = (rng.random(n) < imp.outliers) & hit
    r = np.where(outlier, true_range * rng.uniform(0.2, 0.95, n), r)
    r = np.where(drop, np.nan, r)
    return r, hit & ~drop


def _intensity(
    hits: Hits, dirs: F64, scale: float, rng: np.random.Generator
) -> NDArray[np.float32]:
    """Lambertian-like return strength: reflectivity × |cos incidence|, plus a little noise."""
    refl = MATERIAL_REFLECTIVITY[np.clip(hits.material, 0, None)]
    cos = np.abs(np.einsum("ij,ij->i", hits.normal, dirs))
    value = scale * refl * (0.25 + 0.75 * cos) + rng.normal(0.0, 0.01 * scale, len(refl))
    return np.clip(np.where(hits.hit, value, 0.0), 0.0, None).astype(np.float32)


class OccupancyCounter:
    """Hits and misses per 2D cell from noise-free beams: each beam counts one miss in every
    cell it crosses before its end cell (sampled at half-cell steps) and one hit in the end cell."""

    def __init__(self, lo: F64, hi: F64, resolution: float) -> None:
        self.resolution = resolution
        self.origin = np.floor(np.asarray(lo) / resolution) * resolution
        size = np.ceil((np.asarray(hi) - self.origin) / resolution).astype(int) + 1
        self.width, self.height = int(size[0]), int(size[1])
        self.hits = np.zeros(self.width * self.height, np.int64)
        self.misses = np.zeros(self.width * self.height, np.int64)

    def add(self, origins: F64, dirs: F64, ranges: F64, range_max: float) -> None:
        """Beams from ``origins`` along ``dirs`` (world, projected to xy); inf = free to max.
        Beams whose end falls outside the grid are ignored (the grid covers the building)."""
        hit = np.isfinite(ranges) & (ranges < range_max)
        length = np.where(hit, ranges, range_max)
        flat = np.linalg.norm(dirs[:, :2], axis=1)
        reach = length * flat / self.resolution  # horizontal length in cells
        unit = dirs[:, :2] / np.maximum(flat, 1e-12)[:, None]
        o = (origins[:, :2] - self.origin) / self.resolution  # cell units
        end = o + reach[:, None] * unit
        inside = (
            (end[:, 0] >= 0)
            & (end[:, 0] < self.width)
            & (end[:, 1] >= 0)
            & (end[:, 1] < self.height)
        )
        inside &= (o[:, 0] >= 0) & (o[:, 0] < self.width) & (o[:, 1] >= 0) & (o[:, 1] < self.height)
        o, unit, reach, end, hit = o[inside], unit[inside], reach[inside], end[inside], hit[inside]
        end_cell = end[:, 1].astype(np.int64) * self.width + end[:, 0].astype(np.int64)
        self.hits += np.bincount(end_cell[hit], minlength=len(self.hits))
        step = 0.5  # cells
        counts = np.floor(reach / step).astype(np.int64)
        total = int(counts.sum())
        if total == 0:
            return
        first = np.cumsum(counts) - counts
        k = (np.arange(total, dtype=np.int32) - np.repeat(first.astype(np.int32), counts)).astype(
            np.float32
        )
        k += 0.5
        k *= step
        cx = np.repeat(unit[:, 0].astype(np.float32), counts)
        cx *= k
        cx += np.repeat(o[:, 0].astype(np.float32), counts)
        cy = np.repeat(unit[:, 1].astype(np.float32), counts)
        cy *= k
        cy += np.repeat(o[:, 1].astype(np.float32), counts)
        cells = cy.astype(np.int32)
        cells *= np.int32(self.width)
        cells += cx.astype(np.int32)
        keep = np.ones(total, dtype=bool)
        np.not_equal(cells[1:], cells[:-1], out=keep[1:])
        keep[first[counts > 0]] = True  # each beam's first sample starts a new cell
        keep &= cells != np.repeat(end_cell.astype(np.int32), counts)
        self.misses += np.bincount(cells[keep], minlength=len(self.misses))

    def grid(self) -> OccupancyGrid:
        """Unknown where never observed, occupied where a beam ended, free elsewhere.

        The beams are noise-free and see only the static scene, so every end lies on a surface:
        one hit is proof. A hit-ratio rule (p > 0.5, as before) dropped the walls that beams
        see at grazing angles, since those run through the wall's own cells before they end
        (a corridor wall seen from far along it came out free next to unknown)."""
        total = self.hits + self.misses
        cells = np.full(total.shape, -1, np.int8)
        cells[total > 0] = 0
        cells[self.hits > 0] = 100
        data = cells.reshape(self.height, self.width)
        rows = np.flatnonzero((data >= 0).any(axis=1))
        cols = np.flatnonzero((data >= 0).any(axis=0))
        if len(rows) == 0:
            rows = cols = np.array([0])
        margin = round(0.5 / self.resolution)  # keep half a metre of unknown around
        r0, r1 = max(rows[0] - margin, 0), min(rows[-1] + margin + 1, self.height)
        c0, c1 = max(cols[0] - margin, 0), min(cols[-1] + margin + 1, self.width)
        return OccupancyGrid(
            data=data[r0:r1, c0:c1].copy(),
            resolution=self.resolution,
            origin=(
                float(self.origin[0] + c0 * self.resolution),
                float(self.origin[1] + r0 * self.resolution),
                0.0,
            ),
        )


def _batches(n: int, size: int) -> Iterator[slice]:
    for start in range(0, n, size):
        yield slice(start, min(n, start + size))


def simulate_profiler(
    scene: Scene,
    trajectory: Trajectory,
    T_base_sensor: NDArray[np.float64],
    model: ProfilerModel,
    imperfections: Imperfections,
    rng: np.random.Generator,
    *,
    occupancy: OccupancyCounter | None = None,
    occupancy_step: int = 1,
    progress: Progress = None,
) -> list[LaserScan]:
    """LaserScans over the trajectory; optionally feeds noise-free static beams to ``occupancy``."""
    poser = _Poser(trajectory)
    period = 1.0 / model.rate
    scan_span = model.time_increment * (model.beams - 1)
    stamps = _stamps(trajectory, period, scan_span)
    angles = -model.fov / 2 + model.angle_increment * np.arange(model.beams)
    dirs_s = np.column_stack([np.cos(angles), np.sin(angles), np.zeros(model.beams)])
    offsets = model.time_increment * np.arange(model.beams)
    scans: list[LaserScan] = []
    for sl in _batches(len(stamps), 16):
        st = stamps[sl]
        times = (st[:, None] + offsets[None, :]).reshape(-1)
        origins, dirs = poser.world_rays(times, T_base_sensor, np.tile(dirs_s, (len(st), 1)))
        hits = scene.cast(origins, dirs, times, max_range=model.range_max)
        ranges, _ = _corrupt(hits.range, hits.hit, model.noise, imperfections, rng)
        ranges = np.where(hits.hit, ranges, np.inf)
        ranges = np.where(np.isfinite(ranges) & (ranges >= model.range_max), np.inf, ranges)
        intens = _intensity(hits, dirs, 1000.0, rng)
        if occupancy is not None:
            index = np.arange(sl.start, sl.stop)
            use = np.repeat(index % occupancy_step == 0, model.beams)
            occupancy.add(origins[use], dirs[use], hits.static_range[use], model.range_max)
        r2 = ranges.reshape(len(st), model.beams).astype(np.float32)
        i2 = intens.reshape(len(st), model.beams)
        for j, stamp in enumerate(st):
            scans.append(
                LaserScan(
                    stamp=float(stamp),
                    frame_id=model.frame,
                    angle_min=float(-model.fov / 2),
                    angle_increment=float(model.angle_increment),
                    time_increment=float(model.time_increment),
                    scan_time=float(period),
                    range_min=float(model.range_min),
                    range_max=float(model.range_max),
                    ranges=r2[j],
                    intensities=i2[j],
                )
            )
        if progress is not None:
            progress(len(st))
    return scans


def _stamps(trajectory: Trajectory, period: float, span: float) -> F64:
    """Message stamps every ``period`` s whose measurements lie inside the trajectory."""
    t0 = trajectory.start + 0.005
    count = int(np.floor((trajectory.end - 0.005 - span - t0) / period)) + 1
    return np.asarray(t0 + period * np.arange(max(count, 0)), dtype=np.float64)


def scanner_azimuth(model: ScannerModel, t_rel: F64) -> F64:
    """Head azimuth (rad) at times since the start: a triangle wave over ±sweep/2 around +x."""
    u = np.mod(t_rel / model.period, 1.0)
    tri = np.where(u < 0.5, 2.0 * u, 2.0 - 2.0 * u)
    return -model.sweep / 2 + model.sweep * tri


def simulate_scanner(
    scene: Scene,
    trajectory: Trajectory,
    T_base_sensor: NDArray[np.float64],
    model: ScannerModel,
    imperfections: Imperfections,
    rng: np.random.Generator,
    *,
    progress: Progress = None,
) -> list[PointSlice]:
    """PointSlices (vertical lines) in the scanner's non-rotating frame, per-point times."""
    poser = _Poser(trajectory)
    period = 1.0 / model.slice_rate
    dt = period / model.beams
    stamps = _stamps(trajectory, period, dt * (model.beams - 1))
    elev = np.linspace(model.elevation_min, model.elevation_max, model.beams)
    offsets = dt * np.arange(model.beams)
    t_start = trajectory.start
    slices: list[PointSlice] = []
    per_batch = max(1, 8192 // model.beams)
    for sl in _batches(len(stamps), per_batch):
        st = stamps[sl]
        times = (st[:, None] + offsets[None, :]).reshape(-1)
        az = scanner_azimuth(model, times - t_start)
        el = np.tile(elev, len(st))
        dirs_s = np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        origins, dirs = poser.world_rays(times, T_base_sensor, dirs_s)
        hits = scene.cast(origins, dirs, times, max_range=model.range_max)
        ranges, keep = _corrupt(hits.range, hits.hit, model.noise, imperfections, rng)
        intens = _intensity(hits, dirs, 100.0, rng)
        xyz = dirs_s * np.where(keep, ranges, 0.0)[:, None]
        keep2 = keep.reshape(len(st), model.beams)
        ring = np.arange(model.beams, dtype=np.int32)
        for j, stamp in enumerate(st):
            k = keep2[j]
            rows = slice(j * model.beams, (j + 1) * model.beams)
            slices.append(
                PointSlice(
                    stamp=float(stamp),
                    frame_id=model.frame,
                    xyz=xyz[rows][k],
                    intensity=intens[rows][k],
                    time=times[rows][k],
                    ring=ring[k],
                )
            )
        if progress is not None:
            progress(len(st))
    return slices


def actuated_angle(model: ActuatedModel, t_rel: F64) -> F64:
    """Motor angle θ (rad, wrapped to [-π, π)) at times since the start."""
    theta = 2.0 * np.pi * model.spin_hz * np.asarray(t_rel, dtype=np.float64)
    return np.mod(theta + np.pi, 2.0 * np.pi) - np.pi


def simulate_actuated(
    scene: Scene,
    trajectory: Trajectory,
    T_base_tiltbase: NDArray[np.float64],
    model: ActuatedModel,
    T_moving_laser: NDArray[np.float64],
    imperfections: Imperfections,
    rng: np.random.Generator,
    *,
    progress: Progress = None,
) -> tuple[list[LaserScan], list[JointStateSample]]:
    """LaserScans in the rotating laser frame and the motor's JointStates; the laser sits at
    ``T_moving_laser`` on the part the motor turns."""
    poser = _Poser(trajectory)
    period = 1.0 / model.rate
    stamps = _stamps(trajectory, period, model.time_increment * (model.beams - 1))
    angles = -model.fov / 2 + model.angle_increment * np.arange(model.beams)
    offsets = model.time_increment * np.arange(model.beams)
    t_start = trajectory.start
    scans: list[LaserScan] = []
    for sl in _batches(len(stamps), max(1, 8192 // model.beams)):
        st = stamps[sl]
        times = (st[:, None] + offsets[None, :]).reshape(-1)
        theta = actuated_angle(model, times - t_start)
        a = np.tile(angles, len(st))
        beam = np.column_stack([np.cos(a), np.sin(a), np.zeros(len(a))])
        motor = Rotation.from_rotvec(theta[:, None] * np.array([1.0, 0.0, 0.0]))
        dirs_tb = motor.apply(beam @ T_moving_laser[:3, :3].T)
        origins, dirs = poser.world_rays(times, T_base_tiltbase, dirs_tb)
        if np.any(T_moving_laser[:3, 3]):  # the laser off the axis: its origin turns with it
            offset_tb = motor.apply(np.tile(T_moving_laser[:3, 3], (len(times), 1)))
            origins = origins + poser.world_vectors(times, T_base_tiltbase, offset_tb)
        hits = scene.cast(origins, dirs, times, max_range=model.range_max)
        ranges, _ = _corrupt(hits.range, hits.hit, model.noise, imperfections, rng)
        ranges = np.where(hits.hit, ranges, np.inf)
        ranges = np.where(np.isfinite(ranges) & (ranges >= model.range_max), np.inf, ranges)
        intens = _intensity(hits, dirs, 1000.0, rng)
        r2 = ranges.reshape(len(st), model.beams).astype(np.float32)
        i2 = intens.reshape(len(st), model.beams)
        for j, stamp in enumerate(st):
            scans.append(
                LaserScan(
                    stamp=float(stamp),
                    frame_id=model.frame,
                    angle_min=float(-model.fov / 2),
                    angle_increment=float(model.angle_increment),
                    time_increment=float(model.time_increment),
                    scan_time=float(period),
                    range_min=float(model.range_min),
                    range_max=float(model.range_max),
                    ranges=r2[j],
                    intensities=i2[j],
                )
            )
        if progress is not None:
            progress(len(st))
    joint_times = _stamps(trajectory, 1.0 / model.joint_rate, 0.0)
    theta = actuated_angle(model, joint_times - t_start)
    speed = 2.0 * np.pi * model.spin_hz
    joints = [
        JointStateSample(
            stamp=float(t),
            names=(model.joint,),
            positions=np.array([th]),
            velocities=np.array([speed]),
        )
        for t, th in zip(joint_times, theta, strict=True)
    ]
    return scans, joints
