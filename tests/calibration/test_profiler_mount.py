"""The profiler's roll, pitch and height against the scanner's surfaces: found where sloped
walls show them, held (and said so) where every wall is vertical."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lasermap_cli.calibration.profiler import fit_profiler_mount
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.rig import SensorMount


def _room(slope_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Outward unit normals and offsets (n·x ≤ d inside) of a 10 × 8 × 3 m room whose +x and +y
    walls lean outwards by ``slope_deg`` (0: all vertical)."""
    s = math.radians(slope_deg)
    normals = np.array(
        [
            [math.cos(s), 0.0, -math.sin(s)],
            [-1.0, 0.0, 0.0],
            [0.0, math.cos(s), -math.sin(s)],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
        ]
    )
    offsets = np.array([5.0 * math.cos(s), 5.0, 4.0 * math.cos(s), 4.0, 3.0, 0.0])
    return normals, offsets


def _surfaces(normals: np.ndarray, offsets: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Points on the room's faces (what the scanner saw), 1 mm noise."""
    parts = []
    for n, d in zip(normals, offsets, strict=True):
        u = np.cross(n, [0.0, 0.0, 1.0] if abs(n[2]) < 0.9 else [1.0, 0.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
        ab = rng.uniform(-8.0, 8.0, size=(120_000, 2))
        p = n * d + ab[:, :1] * u + ab[:, 1:] * v
        inside = (p @ normals.T <= offsets + 1e-9).all(axis=1)
        parts.append(p[inside] + rng.normal(scale=0.001, size=(int(inside.sum()), 3)))
    return np.concatenate(parts)


def _profiler_returns(
    normals: np.ndarray,
    offsets: np.ndarray,
    trajectory: Trajectory,
    T_bp: np.ndarray,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """The tilted profiler's returns in its own frame at the trajectory's poses, with a SICK's
    1 cm range noise."""
    angles = np.radians(np.linspace(-135.0, 135.0, 361))
    dirs_p = np.column_stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)])
    points, times = [], []
    for k, t in enumerate(trajectory.times):
        R, c = trajectory.rotations[k].as_matrix(), trajectory.translations[k]
        origin = R @ T_bp[:3, 3] + c
        dirs = dirs_p @ (R @ T_bp[:3, :3]).T
        along = dirs @ normals.T  # > 0: the ray leaves through that face
        with np.errstate(divide="ignore", invalid="ignore"):
            tt = np.where(along > 1e-9, (offsets - normals @ origin) / along, np.inf)
        r = tt.min(axis=1) + rng.normal(scale=0.01, size=len(angles))
        points.append(dirs_p * r[:, None])
        times.append(np.full(len(r), t))
    return np.concatenate(points), np.concatenate(times)


def _walk() -> Trajectory:
    t = np.linspace(0.0, 20.0, 81)
    xy = np.column_stack([2.5 * np.cos(0.3 * t), 2.0 * np.sin(0.3 * t)])
    yaw = 0.3 * t + math.pi / 2
    rotations = Rotation.from_euler("z", yaw[:, None])
    return Trajectory(t, rotations, np.column_stack([xy, np.full(len(t), 1.3)]))


PRIOR = SensorMount(frame="profiler", translation=(0.12, 0.0, 0.08))


@pytest.mark.parametrize(("roll", "pitch", "dz"), [(0.5, -0.4, 0.01), (-0.3, 0.9, -0.006)])
def test_sloped_walls_show_the_profiler_tilt(roll: float, pitch: float, dz: float) -> None:
    rng = np.random.default_rng(0)
    normals, offsets = _room(slope_deg=20.0)
    truth = SensorMount(
        frame="profiler", translation=(0.12, 0.0, 0.08 + dz), rotation_rpy_deg=(roll, pitch, 0.0)
    )
    trajectory = _walk()
    points, times = _profiler_returns(normals, offsets, trajectory, truth.T_base_sensor, rng)
    fit = fit_profiler_mount(
        points, times, trajectory, PRIOR.T_base_sensor, _surfaces(normals, offsets, rng)
    )
    assert fit.held == ()
    found = SensorMount.from_matrix("profiler", fit.T_final)
    assert found.rotation_rpy_deg[0] == pytest.approx(roll, abs=0.05)
    assert found.rotation_rpy_deg[1] == pytest.approx(pitch, abs=0.05)
    assert found.translation[2] == pytest.approx(0.08 + dz, abs=0.003)
    assert all(s < 0.05 for k, s in fit.sigma.items() if k != "z")


def test_vertical_walls_hide_the_tilt_and_the_fit_holds_it() -> None:
    rng = np.random.default_rng(1)
    normals, offsets = _room(slope_deg=0.0)
    truth = SensorMount(
        frame="profiler", translation=(0.12, 0.0, 0.09), rotation_rpy_deg=(0.5, -0.4, 0.0)
    )
    trajectory = _walk()
    points, times = _profiler_returns(normals, offsets, trajectory, truth.T_base_sensor, rng)
    fit = fit_profiler_mount(
        points, times, trajectory, PRIOR.T_base_sensor, _surfaces(normals, offsets, rng)
    )
    assert set(fit.held) == {"roll", "pitch", "z"}
    assert np.array_equal(fit.T_final, PRIOR.T_base_sensor)
    assert fit.sigma["roll"] > 0.05 and fit.sigma["z"] > 0.005
