"""Parameters of a simulated survey and the named presets (``tiny``, ``sample``, ``paper``)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from lasermap_cli.config.base import StageConfig, validate
from lasermap_cli.errors import ConfigError

__all__ = ["PRESETS", "DepthCameraConfig", "RgbCameraConfig", "SurveyConfig", "preset_config"]


class DepthCameraConfig(StageConfig):
    """A Kinect-v2-like depth camera on the rig (``sensor_msgs/Image`` + ``CameraInfo``): an
    ideal pinhole whose depth is cast against the scene at each frame's stamp."""

    width: int = Field(512, ge=8, description="image width, px")
    height: int = Field(424, ge=8, description="image height, px")
    hfov_deg: float = Field(70.6, gt=10, lt=170, description="horizontal field of view, deg")
    rate: float = Field(30.0, gt=0, le=30, description="frames per second")
    depth_min: float = Field(0.5, ge=0, description="nearest measured depth, m")
    depth_max: float = Field(4.5, gt=0, description="farthest measured depth, m")
    noise: float = Field(0.0015, ge=0, description="depth noise sigma, constant part, m")
    noise_growth: float = Field(
        0.0005, ge=0, description="depth noise sigma growing with depth²: σ = noise + this·d², m"
    )
    dropout: float = Field(0.01, ge=0, lt=1, description="fraction of pixels randomly missing")
    edge_jump: float = Field(
        0.05,
        ge=0,
        description="a pixel whose depth differs from a neighbour's by more than this fraction "
        "of its depth is missing (flying pixels at edges; 0: kept); coarse images need more, "
        "the floor's depth changing by about pitch/tan(grazing angle) from row to row",
    )
    dark_reflectivity: float = Field(
        0.32, ge=0, le=1, description="surfaces darker than this return no depth (metal: 0.30)"
    )
    encoding: Literal["32FC1", "16UC1"] = Field(
        "32FC1", description="Image encoding: 32FC1 (m, NaN = none) or 16UC1 (mm, 0 = none)"
    )
    topic: str = Field("/camera/depth/image_raw", min_length=1, description="Image topic")
    info_topic: str = Field(
        "/camera/depth/camera_info", min_length=1, description="CameraInfo topic"
    )
    translation: tuple[float, float, float] = Field(
        (0.15, 0.0, 0.2), description="camera_link in base_link, m"
    )
    rotation_rpy_deg: tuple[float, float, float] = Field(
        (0.0, 8.0, 0.0), description="camera_link roll, pitch (positive: down), yaw in base_link"
    )


class RgbCameraConfig(StageConfig):
    """A colour camera on the rig (``Image`` or ``CompressedImage`` + ``CameraInfo``): a
    pinhole with plumb-bob distortion whose pixels take the colour of the scene's material
    they see (`simulate.camera.MATERIAL_RGB`), with a texture and pixel noise."""

    width: int = Field(192, ge=8, description="image width, px (1920 scaled down)")
    height: int = Field(108, ge=8, description="image height, px (1080 scaled down)")
    hfov_deg: float = Field(78.0, gt=10, lt=170, description="horizontal field of view, deg")
    rate: float = Field(30.0, gt=0, le=60, description="frames per second")
    distortion: tuple[float, float, float, float, float] = Field(
        (-0.08, 0.02, 0.0005, -0.0003, 0.0),
        description="plumb-bob k1 k2 p1 p2 k3 of the lens (the images are distorted)",
    )
    texture: float = Field(12.0, ge=0, le=60, description="texture amplitude, RGB levels")
    noise: float = Field(3.0, ge=0, le=60, description="pixel noise sigma, RGB levels")
    max_range: float = Field(30.0, gt=0, description="farther surfaces show black, m")
    encoding: Literal["rgb8", "bgr8", "mono8", "jpeg", "png"] = Field(
        "rgb8", description="raw Image encoding, or a JPEG/PNG CompressedImage"
    )
    topic: str = Field("/camera/color/image_raw", min_length=1, description="image topic")
    info_topic: str = Field(
        "/camera/color/camera_info", min_length=1, description="CameraInfo topic"
    )
    translation: tuple[float, float, float] = Field(
        (0.15, 0.0, 0.3), description="rgb_camera_link in base_link, m"
    )
    rotation_rpy_deg: tuple[float, float, float] = Field(
        (0.0, 10.0, 0.0), description="rgb_camera_link roll, pitch (down), yaw in base_link"
    )


class SurveyConfig(StageConfig):
    """Everything that defines a simulated survey; the same config and seed give identical data."""

    seed: int = Field(0, description="seed of every random choice (gait phases, noise, guess)")
    duration: float = Field(40.0, gt=0, description="survey length in seconds (standing + walking)")
    start_time: float = Field(1_700_000_000.0, description="log time of the first pose, seconds")
    variant: Literal["rotating", "actuated"] = Field(
        "rotating", description="3D sensor: self-rotating scanner or a 2D lidar on a motor"
    )
    people: int = Field(2, ge=0, le=20, description="people walking through the scene")

    # motion of the carrier
    route: Literal["auto", "atrium", "east", "tour"] = Field(
        "auto", description="walk: a lap of the atrium, the east loop, the full tour, or auto"
    )
    scene_seed: int | None = Field(
        None,
        description="a second walk through the scene of the survey with this seed (None: this "
        "is the first walk): the world frame is that survey's, the walk starts at a point and in "
        "a direction of the route drawn from `seed` (its people and noise too)",
    )
    scene_route: Literal["auto", "atrium", "east", "tour"] | None = Field(
        None, description="the route of the first walk when it differs from `route` (None: same)"
    )
    trajectory_rate: float = Field(400.0, ge=200.0, description="ground-truth pose rate, Hz")
    walk_speed: float = Field(1.2, gt=0.3, lt=2.5, description="nominal walking speed, m/s")
    stand_time: float = Field(1.0, ge=0.0, description="standing still at start and end, s")
    base_height: float = Field(1.3, description="height of base_link above the floor, m")
    step_frequency: float = Field(1.9, gt=0, description="steps per second (vertical bob), Hz")
    bob_amplitude: float = Field(0.0125, ge=0, description="vertical bob, half peak-to-peak, m")
    roll_amplitude_deg: float = Field(1.5, ge=0, description="roll sway at stride frequency, deg")
    pitch_amplitude_deg: float = Field(1.0, ge=0, description="pitch nod at step frequency, deg")
    yaw_amplitude_deg: float = Field(1.5, ge=0, description="yaw wobble at stride frequency, deg")
    lateral_amplitude: float = Field(0.015, ge=0, description="sideways sway, m")

    # horizontal 2D profiler (SICK LMS100-like)
    profiler_rate: float = Field(25.0, gt=0, le=50, description="scans per second")
    profiler_beams: int = Field(541, ge=3, description="beams per scan over the field of view")
    profiler_fov_deg: float = Field(270.0, gt=0, le=360, description="field of view, deg")
    profiler_range_max: float = Field(20.0, gt=0, description="maximum range, m")
    profiler_noise: float = Field(0.01, ge=0, description="range noise sigma, m")

    # self-rotating 3D scanner (Riegl VZ-400-like, line scans on an oscillating head)
    scanner_slice_rate: float = Field(100.0, gt=0, description="vertical line scans per second")
    scanner_beams: int = Field(760, ge=2, description="beams per line over the elevation range")
    scanner_elevation_min_deg: float = Field(-40.0, description="lowest beam elevation, deg")
    scanner_elevation_max_deg: float = Field(60.0, description="highest beam elevation, deg")
    scanner_period: float = Field(
        6.0, gt=0, description="head oscillation period (there and back), s"
    )
    scanner_sweep_deg: float = Field(260.0, gt=0, le=360, description="azimuth range covered, deg")
    scanner_range_max: float = Field(100.0, gt=0, description="maximum range, m")
    scanner_noise: float = Field(0.005, ge=0, description="range noise sigma, m")

    # actuated 2D lidar (variant "actuated": a Hokuyo-like scanner spun about its x axis)
    actuated_rate: float = Field(40.0, gt=0, description="line scans per second")
    actuated_beams: int = Field(1081, ge=3, description="beams per line")
    actuated_fov_deg: float = Field(270.0, gt=0, le=360, description="field of view, deg")
    actuated_spin_hz: float = Field(0.5, gt=0, description="motor revolutions per second")
    actuated_joint_rate: float = Field(100.0, gt=0, description="JointState messages per second")
    actuated_range_max: float = Field(30.0, gt=0, description="maximum range, m")
    actuated_noise: float = Field(0.01, ge=0, description="range noise sigma, m")
    actuated_frames: Literal["flat", "chain"] = Field(
        "flat",
        description="tf layout: flat (base_link → tilt_base → motor → tilt_laser) or chain "
        "(base_link → rot_base → motor → rot_head → hokuyo, the laser offset and turned on the "
        "head)",
    )
    actuated_angle_on: Literal["both", "tf", "joint"] = Field(
        "both", description="where the log carries the motor angle: /tf, /joint_states or both"
    )
    actuated_joint: str = Field("tilt_joint", min_length=1, description="JointState name")

    # wheel odometry (a driven robot's; off for the walking rig): nav_msgs/Odometry on /odom
    odometry_rate: float = Field(0.0, ge=0, le=200, description="messages per second (0: none)")
    odometry_scale_error: float = Field(
        0.02, ge=0, lt=0.5, description="distance scale error (wheel radius), fraction"
    )
    odometry_noise: float = Field(0.01, ge=0, description="translation noise per √m walked, m")
    odometry_yaw_noise_deg: float = Field(0.5, ge=0, description="heading noise per √m walked, deg")

    # optional depth camera (off by default: the logs without it stay byte-identical)
    depth_camera: DepthCameraConfig | None = Field(
        None, description="a depth camera on the rig (Image + CameraInfo topics), or none"
    )

    rgb_camera: RgbCameraConfig | None = Field(
        None, description="a colour camera on the rig (Image/CompressedImage + CameraInfo), or none"
    )

    # the scene (off by default: the logs without it stay byte-identical)
    hard_cases: bool = Field(
        False,
        description="add partitions below the ceiling, glass panels (no return), a railing of "
        "thin bars and open doors to the building",
    )

    # imperfections
    dropout: float = Field(0.01, ge=0, lt=1, description="fraction of returns randomly missing")
    outliers: float = Field(0.001, ge=0, lt=1, description="fraction of spurious short returns")
    guess_rotation_deg: float = Field(3.0, ge=0, description="max rotation error of /tf_static")
    guess_translation_m: float = Field(
        0.05, ge=0, description="max translation error of /tf_static"
    )
    profiler_tilt_deg: tuple[float, float] = Field(
        (0.0, 0.0),
        description="roll, pitch of the profiler as built, deg (its /tf_static says level)",
    )
    scanner_clock_offset: float = Field(
        0.0,
        ge=-0.5,
        le=0.5,
        description="the 3D sensor's stamps run ahead of the profiler's clock by this, s "
        "(the true rig's time_offset is its negative)",
    )

    # ground truth occupancy
    occupancy_resolution: float = Field(0.05, gt=0, description="gt_occupancy cell size, m")
    occupancy_scan_step: int = Field(1, ge=1, description="use every n-th profiler scan for it")


PRESETS: dict[str, dict[str, Any]] = {
    # fast tests: 14 s (a lap of the atrium), full profiler, a light scanner
    "tiny": {
        "duration": 14.0,
        "people": 1,
        "scanner_slice_rate": 50.0,
        "scanner_beams": 100,
    },
    # the committed sample: 40 s, full profiler, 50 lines/s × 150 points
    "sample": {
        "duration": 40.0,
        "people": 2,
        "scanner_slice_rate": 50.0,
        "scanner_beams": 152,
    },
    # the reference size of the paper: 185 s, ≈19,350 lines of ≈750 points
    "paper": {
        "duration": 185.0,
        "route": "tour",
        "people": 4,
        "scanner_slice_rate": 104.6,
        "scanner_beams": 760,
        "occupancy_scan_step": 2,
    },
}


def preset_config(name: str = "sample", **overrides: Any) -> SurveyConfig:
    """The named preset with ``overrides`` (None values ignored) applied, validated."""
    if name not in PRESETS:
        raise ConfigError(f"unknown simulation preset '{name}' (known: {', '.join(PRESETS)})")
    data = dict(PRESETS[name])
    data.update({k: v for k, v in overrides.items() if v is not None})
    return validate(SurveyConfig, data, source=f"preset '{name}'")
