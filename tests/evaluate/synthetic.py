"""Ground truth and survey outputs with known errors, for checking the evaluation figures.

A room (box + pillar) mesh, a walked loop at 400 Hz with gait roll/pitch/bob, a rig; outputs are
the truth moved into the map frame (the first pose) with noise of a known size.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from lasermap_cli.cloud import Cloud
from lasermap_cli.geometry.se3 import from_rotation_translation, invert, transform_points
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.clouds import write_cloud
from lasermap_cli.io.grids import OccupancyGrid, write_map_server
from lasermap_cli.io.rig import Rig, SensorMount, write_rig
from lasermap_cli.io.trajectories import write_tum

F64 = NDArray[np.float64]

T0 = 1_700_000_000.0
TRAJ_NOISE = 0.02  # m per axis, 6-DoF estimate
TRAJ_2D_NOISE = 0.03  # m per axis (x, y), planar estimate
CLOUD_NOISE = 0.01  # m along the surface normal
UNWOUND_NOISE = 0.02
RIG_ERROR_MM = (3.0, -4.0, 0.0)  # scanner translation error: 5 mm
RIG_ERROR_DEG = 0.5  # scanner rotation error about (1, 1, 0)


def _box(lo: F64, hi: F64) -> tuple[F64, NDArray[np.int64]]:
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    v = np.array(
        [[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
         [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], dtype=np.float64,
    )  # fmt: skip
    f = np.array(
        [[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
         [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]], dtype=np.int64,
    )  # fmt: skip
    return v, f


def scene_mesh() -> tuple[F64, NDArray[np.int64]]:
    """A 16 × 12 × 4 m room (centred on the origin) with a 1 m pillar off-centre."""
    room_v, room_f = _box(np.array([-8.0, -6.0, 0.0]), np.array([8.0, 6.0, 4.0]))
    pil_v, pil_f = _box(np.array([1.5, 0.5, 0.0]), np.array([2.5, 1.5, 4.0]))
    return np.vstack([room_v, pil_v]), np.vstack([room_f, pil_f + len(room_v)])


def sample_surface(
    vertices: F64, triangles: NDArray[np.int64], n: int, sigma: float, seed: int
) -> F64:
    """``n`` points uniform on the mesh (area-weighted), displaced along the normal by N(0, σ)."""
    rng = np.random.default_rng(seed)
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    cross = np.cross(b - a, c - a)
    area = 0.5 * np.linalg.norm(cross, axis=1)
    tri = rng.choice(len(triangles), n, p=area / area.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    p = a[tri] + u[:, None] * (b[tri] - a[tri]) + v[:, None] * (c[tri] - a[tri])
    normal = cross[tri] / np.linalg.norm(cross[tri], axis=1, keepdims=True)
    return p + normal * rng.normal(0.0, sigma, (n, 1))


def gt_trajectory() -> Trajectory:
    """40 s around an ellipse (5 × 3.5 m) at 400 Hz; base_link 1.3 m up, with gait sway."""
    t = np.arange(0.0, 40.0, 1.0 / 400.0)
    phase = 2 * np.pi * t / 40.0
    xyz = np.column_stack(
        [
            -1.0 + 5.0 * np.cos(phase),
            3.5 * np.sin(phase),
            1.3 + 0.0125 * np.sin(2 * np.pi * 1.9 * t),
        ]
    )
    heading = np.arctan2(3.5 * np.cos(phase), -5.0 * np.sin(phase))
    rpy = np.column_stack(
        [
            np.radians(1.5) * np.sin(np.pi * 1.9 * t),
            np.radians(1.0) * np.sin(2 * np.pi * 1.9 * t),
            heading,
        ]
    )
    return Trajectory(T0 + t, Rotation.from_euler("xyz", rpy), xyz)


def gt_rig() -> Rig:
    return Rig(
        sensors={
            "profiler": SensorMount(
                "profiler", "/profiler/scan", (0.1, 0.0, 0.05), (0.0, 0.0, 0.0)
            ),
            "scanner": SensorMount(
                "scanner", "/scanner/points", (0.0, 0.0, 0.35), (0.0, -90.0, 0.0)
            ),
        }
    )


def T_world_map(truth: Trajectory) -> F64:
    """The map frame of the 6-DoF estimate: the first true base_link pose."""
    return truth.matrices()[0]


def T_world_map2d(truth: Trajectory) -> F64:
    """The planar map frame: first pose's x, y, height and heading (gravity aligned)."""
    R = truth.rotations[0].as_matrix()
    yaw = np.arctan2(R[1, 0], R[0, 0])
    return from_rotation_translation(Rotation.from_euler("z", yaw), truth.translations[0])


def gt_grid() -> OccupancyGrid:
    """The room at 5 cm: walls and pillar occupied, inside free, a 0.5 m unknown margin."""
    res = 0.05
    origin = (-8.5, -6.5, 0.0)
    cx = origin[0] + (np.arange(340) + 0.5) * res
    cy = origin[1] + (np.arange(260) + 0.5) * res
    x, y = np.meshgrid(cx, cy)
    data = np.full(x.shape, -1, np.int8)
    inside = (np.abs(x) < 8.0) & (np.abs(y) < 6.0)
    data[inside] = 0
    wall = inside & ((np.abs(x) > 7.9) | (np.abs(y) > 5.9))
    pillar = (x > 1.5) & (x < 2.5) & (y > 0.5) & (y < 1.5)
    data[wall | pillar] = 100
    return OccupancyGrid(data, res, origin)


def moved_grid(grid: OccupancyGrid, T_map_world: F64) -> OccupancyGrid:
    """The same cells with the origin expressed in another frame (planar part of the transform)."""
    yaw = float(np.arctan2(T_map_world[1, 0], T_map_world[0, 0]))
    c, s = np.cos(yaw), np.sin(yaw)
    ox, oy, oyaw = grid.origin
    x = c * ox - s * oy + T_map_world[0, 3]
    y = s * ox + c * oy + T_map_world[1, 3]
    return OccupancyGrid(grid.data, grid.resolution, (float(x), float(y), oyaw + yaw))


def write_ground_truth(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    import open3d as o3d

    vertices, triangles = scene_mesh()
    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(triangles.astype(np.int32))
    )
    o3d.io.write_triangle_mesh(str(folder / "gt_scene.ply"), mesh)
    write_tum(folder / "gt_trajectory.tum", gt_trajectory())
    write_rig(folder / "gt_rig.yaml", gt_rig())
    write_map_server(folder / "gt_occupancy.yaml", gt_grid())


def write_outputs(folder: Path, *, points: int = 200_000) -> dict[str, float]:
    """Survey outputs with known errors; returns the expected figures."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(7)
    truth = gt_trajectory()
    times = truth.times[20:-20:20]  # 20 Hz, inside the truth
    T_world_base = truth.interpolate_matrices(times)

    T_map_base = invert(T_world_map(truth)) @ T_world_base
    noise = rng.normal(0.0, TRAJ_NOISE, (len(times), 3))
    T_map_base[:, :3, 3] += noise
    write_tum(folder / "trajectory.tum", Trajectory.from_matrices(times, T_map_base))

    T_map2d_base = invert(T_world_map2d(truth)) @ T_world_base
    R = T_map2d_base[:, :3, :3]
    yaw = np.arctan2(R[:, 1, 0], R[:, 0, 0])
    noise2 = rng.normal(0.0, TRAJ_2D_NOISE, (len(times), 2))
    xyz2 = np.column_stack([T_map2d_base[:, :2, 3] + noise2, np.zeros(len(times))])
    write_tum(
        folder / "trajectory_2d.tum",
        Trajectory(times, Rotation.from_euler("z", yaw[:, None]), xyz2),
    )

    vertices, triangles = scene_mesh()
    cloud_world = sample_surface(vertices, triangles, points, CLOUD_NOISE, seed=1)
    cloud_map = transform_points(invert(T_world_map(truth)), cloud_world)
    write_cloud(folder / "cloud.laz", Cloud.from_xyz(cloud_map), fields=())
    unwound_world = sample_surface(vertices, triangles, points, UNWOUND_NOISE, seed=2)
    unwound_map = transform_points(invert(T_world_map2d(truth)), unwound_world)
    write_cloud(folder / "cloud_unwound.laz", Cloud.from_xyz(unwound_map), fields=())

    write_map_server(folder / "map_2d.yaml", moved_grid(gt_grid(), invert(T_world_map2d(truth))))

    rig = gt_rig()
    scanner = rig.sensors["scanner"]
    axis = np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0)
    T_err = from_rotation_translation(
        Rotation.from_rotvec(np.radians(RIG_ERROR_DEG) * axis), np.array(RIG_ERROR_MM) / 1000.0
    )
    T_est = scanner.T_base_sensor.copy()
    T_est[:3, :3] = T_est[:3, :3] @ T_err[:3, :3]
    T_est[:3, 3] += T_err[:3, 3]
    write_rig(folder / "rig.yaml", rig.with_sensor("scanner", scanner.with_matrix(T_est)))
    return {
        "traj_rms": float(np.sqrt(np.mean(np.sum(noise**2, axis=1)))),
        "traj_2d_rms": float(np.sqrt(np.mean(np.sum(noise2**2, axis=1)))),
    }
