"""A tiny survey cast into the simulator's building: rays from a few poses in one room, with
the true surface normal of every return (`Scene.cast`) for ground truth."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.simulate.scene import Scene, building_floor

F64 = NDArray[np.float64]
#: the south-middle room (x 10..20, y 0..7): a table, a box, a door onto the corridor
ROOM_POSES = np.array(
    [(11.5, 2.0), (13.0, 5.5), (16.0, 5.8), (18.0, 4.0), (19.0, 2.5), (16.5, 1.2), (12.0, 1.0)]
)
SENSOR_HEIGHT = 1.6
T0 = 1_700_000_000.0


@dataclass(frozen=True)
class SyntheticSurvey:
    """Points (N, 3) with time (N,), the sensor position of each (N, 3) and the true unit normal
    of the surface hit (N, 3, facing the sensor); the trajectory of the sensor."""

    scene: Scene
    points: F64
    time: F64
    origins: F64
    normals: F64
    trajectory: Trajectory


def room_survey(
    rays_per_pose: int = 24_000, *, noise: float = 0.001, seed: int = 0, step: float = 0.5
) -> SyntheticSurvey:
    """Rays uniformly over the sphere from poses ``step`` m apart along the room's path."""
    rng = np.random.default_rng(seed)
    scene = building_floor()
    path = [ROOM_POSES[0]]
    for a, b in itertools.pairwise(ROOM_POSES):
        k = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
        path += [a + (b - a) * (i / k) for i in range(1, k + 1)]
    xy = np.array(path)
    per = max(rays_per_pose * len(ROOM_POSES) // len(xy), 1)
    times = T0 + np.arange(len(xy)) * 1.0
    origins = np.repeat(np.column_stack([xy, np.full(len(xy), SENSOR_HEIGHT)]), per, axis=0)
    t = np.repeat(times, per) + np.tile(np.linspace(0.0, 0.5, per), len(xy))
    d = rng.normal(size=(len(origins), 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    hits = scene.cast(origins, d, max_range=15.0, with_people=False)
    ok = hits.hit
    r = hits.range[ok] + rng.normal(0.0, noise, int(ok.sum()))
    points = origins[ok] + r[:, None] * d[ok]
    # the sensor stands at each pose while its rays are cast (0.5 s), then moves on
    still = np.repeat(np.column_stack([xy, np.full(len(xy), SENSOR_HEIGHT)]), 2, axis=0)
    stamps = np.column_stack([times, times + 0.5]).reshape(-1)
    trajectory = Trajectory(stamps, Rotation.identity(len(stamps)), still)
    return SyntheticSurvey(scene, points, t[ok], origins[ok], hits.normal[ok], trajectory)


def true_band_grid(
    scene: Scene,
    bounds: tuple[float, float, float, float],
    resolution: float,
    seeds_xy: F64,
    *,
    step_height: float = 0.1,
    robot_height: float = 1.0,
) -> tuple[NDArray[np.int8], tuple[float, float]]:
    """The scene's true navigation map (floor at z = 0): occupied where a wall, box top, table
    or pillar reaches into the band ``(step_height, robot_height]``; free where the rest is
    4-connected to a seed; unknown elsewhere. Returns (H, W) int8 states and the origin."""
    from scipy.ndimage import label

    x0, y0, x1, y1 = bounds
    w = int(np.ceil((x1 - x0) / resolution))
    h = int(np.ceil((y1 - y0) / resolution))
    occupied = np.zeros((h, w), bool)

    def mark(xy: F64) -> None:
        ij = np.floor((xy - (x0, y0)) / resolution).astype(np.int64)
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        occupied[ij[ok, 1], ij[ok, 0]] = True

    def overlaps(z0: F64, z1: F64) -> NDArray[np.bool_]:
        return (z1 > step_height) & (z0 <= robot_height)

    for a, b in zip(
        scene.wall_a[overlaps(*scene.wall_z.T)],
        scene.wall_b[overlaps(*scene.wall_z.T)],
        strict=True,
    ):
        k = max(int(np.linalg.norm(b - a) / (resolution / 4)), 1)
        mark(a + (b - a) * np.linspace(0.0, 1.0, k + 1)[:, None])
    centres = np.stack(
        np.meshgrid(x0 + (np.arange(w) + 0.5) * resolution, y0 + (np.arange(h) + 0.5) * resolution),
        axis=-1,
    )
    in_band = (scene.rect_z > step_height) & (scene.rect_z <= robot_height)
    for c, half, yaw in zip(
        scene.rect_center[in_band], scene.rect_half[in_band], scene.rect_yaw[in_band], strict=True
    ):
        d = centres - c
        u = d[..., 0] * np.cos(yaw) + d[..., 1] * np.sin(yaw)
        v = -d[..., 0] * np.sin(yaw) + d[..., 1] * np.cos(yaw)
        occupied |= (np.abs(u) <= half[0]) & (np.abs(v) <= half[1])
    for c, r in zip(
        scene.cyl_center[overlaps(*scene.cyl_z.T)],
        scene.cyl_radius[overlaps(*scene.cyl_z.T)],
        strict=True,
    ):
        occupied |= np.linalg.norm(centres - c, axis=-1) <= r + resolution / 2
    labels, _ = label(~occupied)
    seeds = np.floor((np.asarray(seeds_xy) - (x0, y0)) / resolution).astype(np.int64)
    seed_labels = np.unique(labels[seeds[:, 1], seeds[:, 0]])
    data = np.full((h, w), -1, np.int8)
    data[np.isin(labels, seed_labels[seed_labels > 0])] = 0
    data[occupied] = 100
    return data, (x0, y0)


def step_floor(step: float, *, spacing: float = 0.01) -> tuple[F64, F64]:
    """A floor 4 × 2 m at z = 0.02 for x < 2 and ``step`` higher beyond, no wall between (a ledge):
    points on a ``spacing`` grid and their sensor at (1, 1, 1.5)."""
    x, y = np.meshgrid(np.arange(0.0, 4.0, spacing) + spacing / 2, np.arange(0.0, 2.0, spacing))
    x, y = x.reshape(-1), y.reshape(-1)
    z = np.where(x < 2.0, 0.02, 0.02 + step)
    points = np.column_stack([x, y, z])
    return points, np.tile([1.0, 1.0, 1.5], (len(points), 1))
