"""The simulated depth camera: an ideal pinhole on the rig whose depth is cast against the scene.

Every pixel's ray (`lasermap_cli.depth2scan.pixel_rays`, the same back-projection the virtual
scans use) is cast from the camera pose at the frame's stamp (a global shutter), and its
range turned into depth along the optical axis. Imperfections follow a Kinect v2: noise
growing with depth², no depth on dark surfaces, flying pixels at depth edges removed, random
dropouts, and nothing outside ``depth_min…depth_max``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.depth2scan import pixel_rays
from lasermap_cli.geometry.se3 import from_rotation_translation, rpy_deg_to_rotation
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.images import CameraInfo
from lasermap_cli.simulate.config import DepthCameraConfig
from lasermap_cli.simulate.scene import MATERIAL_REFLECTIVITY, Scene

__all__ = [
    "CAMERA_FRAME",
    "OPTICAL_FRAME",
    "T_LINK_OPTICAL",
    "DepthFrame",
    "camera_info",
    "render_depth",
    "simulate_depth_camera",
]

F64 = NDArray[np.float64]
CAMERA_FRAME = "camera_link"  # REP 103 body frame of the camera (x forward)
OPTICAL_FRAME = "camera_depth_optical_frame"  # REP 103 optical frame (z forward, y down)
#: optical axes in camera_link: x right = −y, y down = −z, z forward = x
T_LINK_OPTICAL = np.array(
    [[0.0, 0.0, 1.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)


@dataclass(frozen=True)
class DepthFrame:
    """One simulated depth image: float32 metres (H, W), NaN where the camera has none."""

    stamp: float
    depth: NDArray[np.float32]


def camera_info(config: DepthCameraConfig, stamp: float = 0.0) -> CameraInfo:
    """The camera's pinhole calibration: square pixels, principal point at the centre."""
    f = (config.width / 2.0) / math.tan(math.radians(config.hfov_deg) / 2.0)
    K = np.array(
        [[f, 0.0, (config.width - 1) / 2.0], [0.0, f, (config.height - 1) / 2.0], [0, 0, 1.0]]
    )
    return CameraInfo(stamp, OPTICAL_FRAME, config.width, config.height, K, (), "plumb_bob")


def T_base_link(config: DepthCameraConfig) -> F64:
    """``T_base_link_camera_link``: the camera's mount on the rig."""
    return from_rotation_translation(
        rpy_deg_to_rotation(config.rotation_rpy_deg), config.translation
    )


def render_depth(
    scene: Scene,
    T_world_optical: F64,
    rays: F64,
    shape: tuple[int, int],
    *,
    time: float | None = None,
    max_range: float = 20.0,
) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """Noise-free depth (H, W) float32 (inf where nothing is hit) and the material per pixel
    for pixel ``rays`` (``z = 1``, optical frame) seen from ``T_world_optical``."""
    norm = np.linalg.norm(rays, axis=1)
    dirs = (rays / norm[:, None]) @ T_world_optical[:3, :3].T
    origins = np.broadcast_to(T_world_optical[:3, 3], dirs.shape)
    times = None if time is None else np.full(len(dirs), time)
    hits = scene.cast(origins, dirs, times, max_range=max_range)
    depth = (hits.range / norm).astype(np.float32).reshape(shape)
    return depth, hits.material.reshape(shape)


def _edges(depth: NDArray[np.float32], jump: float) -> NDArray[np.bool_]:
    """Pixels whose depth differs from a 4-neighbour's by more than ``jump`` × depth."""
    out = np.zeros(depth.shape, dtype=bool)
    with np.errstate(invalid="ignore"):
        dv = np.abs(np.diff(depth, axis=0))
        dh = np.abs(np.diff(depth, axis=1))
        lim_v = jump * np.minimum(depth[1:], depth[:-1])
        lim_h = jump * np.minimum(depth[:, 1:], depth[:, :-1])
        bad_v = ~(dv <= lim_v)  # inf - inf, a hit next to none: an edge too
        bad_h = ~(dh <= lim_h)
    both_none_v = np.isinf(depth[1:]) & np.isinf(depth[:-1])
    both_none_h = np.isinf(depth[:, 1:]) & np.isinf(depth[:, :-1])
    bad_v &= ~both_none_v
    bad_h &= ~both_none_h
    out[1:] |= bad_v
    out[:-1] |= bad_v
    out[:, 1:] |= bad_h
    out[:, :-1] |= bad_h
    return out


def simulate_depth_camera(
    scene: Scene,
    trajectory: Trajectory,
    config: DepthCameraConfig,
    rng: np.random.Generator,
    *,
    progress: Callable[[int], None] | None = None,
) -> list[DepthFrame]:
    """Depth frames every ``1/rate`` s along the trajectory (see the module docstring)."""
    info = camera_info(config)
    rays = pixel_rays(info)
    shape = (config.height, config.width)
    T_base_optical = T_base_link(config) @ T_LINK_OPTICAL
    period = 1.0 / config.rate
    t0 = trajectory.start + 0.005
    count = int(np.floor((trajectory.end - 0.005 - t0) / period)) + 1
    stamps = t0 + period * np.arange(max(count, 0))
    poses = trajectory.interpolate_matrices(stamps)
    frames: list[DepthFrame] = []
    for stamp, T_world_base in zip(stamps, poses, strict=True):
        depth, material = render_depth(
            scene,
            T_world_base @ T_base_optical,
            rays,
            shape,
            time=float(stamp),
            max_range=config.depth_max * 2.0,
        )
        missing = ~np.isfinite(depth)
        if config.edge_jump > 0:
            missing |= _edges(depth, config.edge_jump)
        missing |= MATERIAL_REFLECTIVITY[np.clip(material, 0, None)] < config.dark_reflectivity
        missing |= rng.random(shape) < config.dropout
        sigma = config.noise + config.noise_growth * np.square(np.nan_to_num(depth, posinf=0.0))
        noisy = (depth + rng.normal(0.0, 1.0, shape) * sigma).astype(np.float32)
        missing |= ~((noisy >= config.depth_min) & (noisy <= config.depth_max))
        noisy[missing] = np.nan
        frames.append(DepthFrame(float(stamp), noisy))
        if progress is not None:
            progress(1)
    return frames
