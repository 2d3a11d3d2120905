"""The simulated cameras: a depth camera (an ideal pinhole whose depth is cast against the scene)
and a colour camera (a distorted pinhole whose pixels show the colour of the material they see).

Every pixel's ray (`lasermap_cli.depth2scan.pixel_rays`, the same back-projection the virtual
scans use) is cast from the camera pose at the frame's stamp (a global shutter), and its
range turned into depth along the optical axis. Imperfections follow a Kinect v2: noise
growing with depth², no depth on dark surfaces, flying pixels at depth edges removed, random
dropouts, and nothing outside ``depth_min…depth_max``.

The colour camera casts the ray of each pixel through its plumb-bob lens (the rays of
`pixel_rays` undistort, so the images are distorted as a real lens's) at the frame's stamp;
a pixel shows its material's `MATERIAL_RGB` plus a texture fixed to the surface (a product of
sines of the hit point, so that views agree on it) and Gaussian noise; nothing hit is black.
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
from lasermap_cli.simulate.config import DepthCameraConfig, RgbCameraConfig
from lasermap_cli.simulate.scene import MATERIAL_REFLECTIVITY, Scene

__all__ = [
    "CAMERA_FRAME",
    "MATERIAL_RGB",
    "OPTICAL_FRAME",
    "RGB_CAMERA_FRAME",
    "RGB_OPTICAL_FRAME",
    "T_LINK_OPTICAL",
    "DepthFrame",
    "RgbFrame",
    "T_base_rgb_link",
    "camera_info",
    "render_depth",
    "rgb_camera_info",
    "simulate_depth_camera",
    "simulate_rgb_camera",
]

F64 = NDArray[np.float64]
CAMERA_FRAME = "camera_link"  # REP 103 body frame of the camera (x forward)
OPTICAL_FRAME = "camera_depth_optical_frame"  # REP 103 optical frame (z forward, y down)
RGB_CAMERA_FRAME = "rgb_camera_link"
RGB_OPTICAL_FRAME = "rgb_camera_optical_frame"
#: material id → RGB: wall, floor, ceiling, wood, metal, concrete, person (pairwise ≥ 80 apart)
MATERIAL_RGB = np.array(
    [
        [215, 200, 150],  # wall: beige
        [140, 60, 50],  # floor: red-brown tiles
        [235, 235, 240],  # ceiling: white
        [150, 100, 20],  # wood: brown
        [50, 90, 180],  # metal: blue paint
        [120, 140, 120],  # concrete: grey-green
        [40, 160, 60],  # person: green jacket
    ],
    dtype=np.float64,
)
_TEXTURE_PERIOD = 0.4  # m: the texture's spatial period on every surface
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


@dataclass(frozen=True)
class RgbFrame:
    """One simulated colour image: (H, W, 3) uint8 RGB."""

    stamp: float
    rgb: NDArray[np.uint8]


def rgb_camera_info(config: RgbCameraConfig, stamp: float = 0.0) -> CameraInfo:
    """The colour camera's calibration: square pixels, principal point at the centre, the
    lens's plumb-bob coefficients."""
    f = (config.width / 2.0) / math.tan(math.radians(config.hfov_deg) / 2.0)
    K = np.array(
        [[f, 0.0, (config.width - 1) / 2.0], [0.0, f, (config.height - 1) / 2.0], [0, 0, 1.0]]
    )
    D = tuple(float(d) for d in config.distortion)
    return CameraInfo(stamp, RGB_OPTICAL_FRAME, config.width, config.height, K, D, "plumb_bob")


def T_base_rgb_link(config: RgbCameraConfig) -> F64:
    """``T_base_link_rgb_camera_link``: the colour camera's mount on the rig."""
    return from_rotation_translation(
        rpy_deg_to_rotation(config.rotation_rpy_deg), config.translation
    )


def surface_rgb(material: NDArray[np.int64], points: F64, texture: float) -> F64:
    """The true colour (float RGB) of scene points of ``material``; black where none (−1)."""
    k = 2.0 * math.pi / _TEXTURE_PERIOD
    pattern = np.sin(k * points[:, 0]) * np.sin(k * points[:, 1]) * np.sin(k * points[:, 2])
    rgb = MATERIAL_RGB[np.clip(material, 0, None)] + texture * np.nan_to_num(pattern)[:, None]
    rgb[material < 0] = 0.0
    return rgb


def simulate_rgb_camera(
    scene: Scene,
    trajectory: Trajectory,
    config: RgbCameraConfig,
    rng: np.random.Generator,
    *,
    progress: Callable[[int], None] | None = None,
) -> list[RgbFrame]:
    """Colour frames every ``1/rate`` s along the trajectory (see the module docstring)."""
    rays = pixel_rays(rgb_camera_info(config))
    norm = np.linalg.norm(rays, axis=1)
    unit = rays / norm[:, None]
    T_base_optical = T_base_rgb_link(config) @ T_LINK_OPTICAL
    period = 1.0 / config.rate
    t0 = trajectory.start + 0.005
    count = int(np.floor((trajectory.end - 0.005 - t0) / period)) + 1
    stamps = t0 + period * np.arange(max(count, 0))
    frames: list[RgbFrame] = []
    shape = (config.height, config.width, 3)
    for stamp, T_world_base in zip(stamps, trajectory.interpolate_matrices(stamps), strict=True):
        T = T_world_base @ T_base_optical
        dirs = unit @ T[:3, :3].T
        origins = np.broadcast_to(T[:3, 3], dirs.shape)
        hits = scene.cast(
            origins, dirs, np.full(len(dirs), float(stamp)), max_range=config.max_range
        )
        rng_ = np.where(np.isfinite(hits.range), hits.range, 0.0)
        material = np.where(np.isfinite(hits.range), hits.material, -1)
        rgb = surface_rgb(material, origins + dirs * rng_[:, None], config.texture)
        rgb += rng.normal(0.0, config.noise, rgb.shape)
        image = np.clip(np.rint(rgb), 0, 255).astype(np.uint8).reshape(shape)
        frames.append(RgbFrame(float(stamp), image))
        if progress is not None:
            progress(1)
    return frames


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
