"""`simulate_survey`: scene + walk + sensors → a `SimulatedSurvey` held in memory.

The world frame is the building moved so that the first ground-truth base_link pose has
x = y = 0 and yaw = 0 (the floor stays at z = 0): a 2D map built in the ``map`` frame
(origin at the first base_link pose) then lines up with gt_occupancy without alignment,
up to the small roll/pitch of the carrier standing still.

A second walk (``scene_seed`` set) keeps the world frame of the first walk, the survey of seed
``scene_seed`` with the same duration and route (``scene_route`` when that one took another):
its ground truth is then in the frame of a map built from the first walk. Its own ``seed``
draws where on the route it starts, the direction it walks, its people and its noise.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.grids import OccupancyGrid
from lasermap_cli.io.records import JointStateSample, LaserScan, OdometrySample, PointSlice
from lasermap_cli.io.rig import Actuation, Rig, SensorMount
from lasermap_cli.simulate.camera import (
    DepthFrame,
    RgbFrame,
    simulate_depth_camera,
    simulate_rgb_camera,
)
from lasermap_cli.simulate.config import SurveyConfig
from lasermap_cli.simulate.motion import PeopleModel, carrier_trajectory
from lasermap_cli.simulate.odometry import wheel_odometry
from lasermap_cli.simulate.scene import Scene, building_floor
from lasermap_cli.simulate.sensors import (
    ActuatedModel,
    Imperfections,
    OccupancyCounter,
    ProfilerModel,
    ScannerModel,
    simulate_actuated,
    simulate_profiler,
    simulate_scanner,
)

__all__ = [
    "ODOMETRY_TOPIC",
    "PROFILER_TOPIC",
    "SCANNER_TOPIC",
    "TILT_JOINT",
    "TILT_TOPIC",
    "SimulatedSurvey",
    "perturb_mount",
    "simulate_survey",
    "true_rig",
]

PROFILER_TOPIC = "/profiler/scan"
SCANNER_TOPIC = "/scanner/points"
TILT_TOPIC = "/tilt/scan"
JOINT_TOPIC = "/joint_states"
ODOMETRY_TOPIC = "/odom"
# people keep this distance (centre to the carrier's base_link) instead of walking through the
# surveyor: 0.2 m of their radius, about 0.4 m of the carrier and the rig
PEOPLE_CLEARANCE = 0.6
TILT_JOINT = "tilt_joint"
F64 = NDArray[np.float64]


@dataclass(frozen=True)
class SimulatedSurvey:
    """A simulated survey in memory: data as the decoders would give it, plus ground truth."""

    config: SurveyConfig
    gt_trajectory: Trajectory
    gt_rig: Rig
    guess_rig: Rig
    profiler_scans: list[LaserScan]
    scanner_slices: list[PointSlice]
    joint_states: list[JointStateSample]
    scene: Scene
    gt_occupancy: OccupancyGrid
    actuated_scans: list[LaserScan] = field(default_factory=list)  # variant "actuated" only
    odometry: list[OdometrySample] = field(default_factory=list)  # config.odometry_rate > 0
    depth_frames: list[DepthFrame] = field(default_factory=list)  # config.depth_camera set
    rgb_frames: list[RgbFrame] = field(default_factory=list)  # config.rgb_camera set
    summary: dict[str, Any] = field(default_factory=dict)


def true_rig(variant: str, config: SurveyConfig | None = None) -> Rig:
    """The rig as built: profiler level in front of/above base_link, 3D sensor above it.

    The actuated lidar's tf layout follows ``config.actuated_frames``: ``flat`` turns the laser
    frame itself on the motor; ``chain`` puts it on a head (``rot_head``) turned by the motor of
    ``rot_base``, offset from the axis and yawed by 90° on it.
    """
    profiler = SensorMount(
        frame="profiler",
        topic=PROFILER_TOPIC,
        translation=(0.12, 0.0, 0.08),
        rotation_rpy_deg=(0.0, 0.0, 0.0),
    )
    if variant == "actuated":
        chain = config is not None and config.actuated_frames == "chain"
        joint = config.actuated_joint if config is not None else TILT_JOINT
        actuation = (
            Actuation(
                laser_frame="hokuyo",
                moving_frame="rot_head",
                laser_translation=(0.02, 0.0, 0.03),
                laser_rotation_rpy_deg=(0.0, 0.0, 90.0),
                joint=joint,
                joint_topic=JOINT_TOPIC,
                joint_axis=(1.0, 0.0, 0.0),
            )
            if chain
            else Actuation(
                laser_frame="tilt_laser",
                joint=joint,
                joint_topic=JOINT_TOPIC,
                joint_axis=(1.0, 0.0, 0.0),
            )
        )
        third = (
            "actuated",
            SensorMount(
                frame="rot_base" if chain else "tilt_base",
                topic=TILT_TOPIC,
                translation=(0.05, 0.0, 0.32),
                rotation_rpy_deg=(0.4, -0.6, 0.3),
                actuation=actuation,
            ),
        )
    else:
        third = (
            "scanner",
            SensorMount(
                frame="scanner",
                topic=SCANNER_TOPIC,
                translation=(-0.04, 0.01, 0.35),
                rotation_rpy_deg=(0.6, -1.1, 0.4),
            ),
        )
    return Rig(base_frame="base_link", sensors={"profiler": profiler, third[0]: third[1]})


def _as_built(rig: Rig, third_role: str, config: SurveyConfig) -> Rig:
    """The rig as built: the profiler tilted by ``profiler_tilt_deg`` (the guess says level) and
    the 3D sensor's clock ahead by ``scanner_clock_offset`` (its true ``time_offset`` undoes it)."""
    profiler = rig.sensor("profiler")
    roll, pitch = config.profiler_tilt_deg
    if roll or pitch:
        r0, p0, y0 = profiler.rotation_rpy_deg
        profiler = replace(profiler, rotation_rpy_deg=(r0 + roll, p0 + pitch, y0))
    third = rig.sensor(third_role)
    if config.scanner_clock_offset:
        third = replace(third, time_offset=third.time_offset - config.scanner_clock_offset)
    return rig.with_sensor("profiler", profiler).with_sensor(third_role, third)


def perturb_mount(
    mount: SensorMount, max_rotation_deg: float, max_translation: float, rng: np.random.Generator
) -> SensorMount:
    """A wrong-but-close guess: rotation off by 50-100 % of the maximum about a random axis,
    translation off by 40-100 % of the maximum in a random direction."""
    T = mount.T_base_sensor.copy()
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = math.radians(max_rotation_deg) * rng.uniform(0.5, 1.0)
    shift = rng.normal(size=3)
    shift *= max_translation * rng.uniform(0.4, 1.0) / np.linalg.norm(shift)
    R = Rotation.from_rotvec(axis * angle) * Rotation.from_matrix(T[:3, :3])
    T[:3, :3] = R.as_matrix()
    T[:3, 3] = T[:3, 3] + shift
    return mount.with_matrix(T)


def _move_scene(scene: Scene, x0: float, y0: float, yaw0: float) -> Scene:
    """Express the scene in the frame whose origin is (x0, y0) with heading yaw0."""
    c, s = math.cos(yaw0), math.sin(yaw0)
    R = np.array([[c, s], [-s, c]])  # world -> new

    def move(p: F64) -> F64:
        return (p - (x0, y0)) @ R.T

    people = scene.people

    def moved_people(times: F64) -> F64:
        assert people is not None
        return move(people(times))

    return replace(
        scene,
        wall_a=move(scene.wall_a),
        wall_b=move(scene.wall_b),
        rect_center=move(scene.rect_center),
        rect_yaw=scene.rect_yaw - yaw0,
        cyl_center=move(scene.cyl_center),
        people=None if people is None else moved_people,
    )


def _walk(
    config: SurveyConfig,
    rng: np.random.Generator,
    route: str,
    start_fraction: float,
    reverse: bool,
) -> tuple[Trajectory, dict[str, float | str | int]]:
    """The carrier's walk in the building frame (``carrier_trajectory`` with the config's gait)."""
    return carrier_trajectory(
        duration=config.duration,
        start_time=config.start_time,
        rate=config.trajectory_rate,
        walk_speed=config.walk_speed,
        stand_time=config.stand_time,
        base_height=config.base_height,
        step_frequency=config.step_frequency,
        bob_amplitude=config.bob_amplitude,
        roll_amplitude_deg=config.roll_amplitude_deg,
        pitch_amplitude_deg=config.pitch_amplitude_deg,
        yaw_amplitude_deg=config.yaw_amplitude_deg,
        lateral_amplitude=config.lateral_amplitude,
        rng=rng,
        route=route,
        start_fraction=start_fraction,
        reverse=reverse,
    )


def _first_pose(trajectory: Trajectory) -> tuple[float, float, float]:
    """x, y and heading (rad) of the first pose: the world frame's origin in the building."""
    x_axis = trajectory.rotations[0].apply([1.0, 0.0, 0.0])
    yaw0 = math.atan2(x_axis[1], x_axis[0])
    return float(trajectory.translations[0, 0]), float(trajectory.translations[0, 1]), yaw0


def simulate_survey(
    config: SurveyConfig, *, progress: Callable[[int], None] | None = None
) -> SimulatedSurvey:
    """Simulate the survey ``config`` describes; ``progress`` advances by messages produced."""
    # the 7th stream (odometry) and the 8th (depth camera) were added later: spawned children
    # do not depend on the count, so the first six draw as before
    seeds = np.random.SeedSequence(config.seed).spawn(8)
    rng_motion, rng_people, rng_prof, rng_scan, rng_guess, rng_joint, rng_odom, rng_depth = (
        np.random.default_rng(s) for s in seeds
    )
    start_fraction, reverse = 0.0, False
    if config.scene_seed is not None:  # a 9th stream, so the first eight draw as before
        rng_walk = np.random.default_rng(np.random.SeedSequence(config.seed).spawn(9)[8])
        start_fraction, reverse = float(rng_walk.uniform()), bool(rng_walk.uniform() < 0.5)
    traj_b, walk = _walk(config, rng_motion, config.route, start_fraction, reverse)
    # world frame: the first pose of the first walk at the origin, heading +x
    if config.scene_seed is None:
        x0, y0, yaw0 = _first_pose(traj_b)
    else:
        first_rng = np.random.default_rng(np.random.SeedSequence(config.scene_seed).spawn(8)[0])
        first, _ = _walk(config, first_rng, config.scene_route or config.route, 0.0, False)
        x0, y0, yaw0 = _first_pose(first)
    undo = Rotation.from_euler("z", -yaw0)
    xy = (traj_b.translations[:, :2] - (x0, y0)) @ np.array(
        [[math.cos(yaw0), -math.sin(yaw0)], [math.sin(yaw0), math.cos(yaw0)]]
    )
    trajectory = Trajectory(
        traj_b.times, undo * traj_b.rotations, np.column_stack([xy, traj_b.translations[:, 2]])
    )
    people = replace(
        PeopleModel.random(config.people, config.start_time, rng_people),
        carrier=lambda times: np.column_stack(
            [np.interp(times, traj_b.times, traj_b.translations[:, k]) for k in (0, 1)]
        ),
        clearance=PEOPLE_CLEARANCE,
    )
    scene = _move_scene(
        building_floor(people.centres if config.people > 0 else None, hard_cases=config.hard_cases),
        x0,
        y0,
        yaw0,
    )

    level_rig = true_rig(config.variant, config)
    third_role = "actuated" if config.variant == "actuated" else "scanner"
    guess_rig = level_rig.with_sensor(
        third_role,
        perturb_mount(
            level_rig.sensor(third_role),
            config.guess_rotation_deg,
            config.guess_translation_m,
            rng_guess,
        ),
    )
    gt_rig = _as_built(level_rig, third_role, config)
    imperfections = Imperfections(dropout=config.dropout, outliers=config.outliers)

    verts, _ = scene.mesh(cylinder_segments=8)
    lo = verts[:, :2].min(axis=0) - 1.0
    hi = verts[:, :2].max(axis=0) + 1.0
    occupancy = OccupancyCounter(lo, hi, config.occupancy_resolution)
    profiler_model = ProfilerModel(
        frame="profiler",
        rate=config.profiler_rate,
        beams=config.profiler_beams,
        fov=math.radians(config.profiler_fov_deg),
        range_min=0.05,
        range_max=config.profiler_range_max,
        noise=config.profiler_noise,
    )
    scans = simulate_profiler(
        scene,
        trajectory,
        gt_rig.sensor("profiler").T_base_sensor,
        profiler_model,
        imperfections,
        rng_prof,
        occupancy=occupancy,
        occupancy_step=config.occupancy_scan_step,
        progress=progress,
    )
    slices: list[PointSlice] = []
    joints: list[JointStateSample] = []
    actuated: list[LaserScan] = []
    if config.variant == "rotating":
        scanner_model = ScannerModel(
            frame="scanner",
            slice_rate=config.scanner_slice_rate,
            beams=config.scanner_beams,
            elevation_min=math.radians(config.scanner_elevation_min_deg),
            elevation_max=math.radians(config.scanner_elevation_max_deg),
            period=config.scanner_period,
            sweep=math.radians(config.scanner_sweep_deg),
            range_max=config.scanner_range_max,
            noise=config.scanner_noise,
        )
        slices = simulate_scanner(
            scene,
            trajectory,
            gt_rig.sensor("scanner").T_base_sensor,
            scanner_model,
            imperfections,
            rng_scan,
            progress=progress,
        )
    else:
        actuation = gt_rig.sensor("actuated").actuation
        assert actuation is not None
        actuated_model = ActuatedModel(
            frame=actuation.laser_frame or "tilt_laser",
            rate=config.actuated_rate,
            beams=config.actuated_beams,
            fov=math.radians(config.actuated_fov_deg),
            spin_hz=config.actuated_spin_hz,
            joint_rate=config.actuated_joint_rate,
            joint=config.actuated_joint,
            range_min=0.05,
            range_max=config.actuated_range_max,
            noise=config.actuated_noise,
        )
        actuated, joints = simulate_actuated(
            scene,
            trajectory,
            gt_rig.sensor("actuated").T_base_sensor,
            actuated_model,
            actuation.T_moving_laser,
            imperfections,
            rng_joint,
            progress=progress,
        )
    if config.scanner_clock_offset:  # the 3D sensor stamps by its own clock (joint states too)
        delta = config.scanner_clock_offset
        slices = [replace(s, stamp=s.stamp + delta, time=s.time + delta) for s in slices]
        actuated = [replace(s, stamp=s.stamp + delta) for s in actuated]
        joints = [replace(j, stamp=j.stamp + delta) for j in joints]
    odometry = (
        wheel_odometry(
            trajectory,
            config.odometry_rate,
            scale_error=config.odometry_scale_error,
            noise=config.odometry_noise,
            yaw_noise=math.radians(config.odometry_yaw_noise_deg),
            rng=rng_odom,
        )
        if config.odometry_rate > 0
        else []
    )
    depth_frames = (
        simulate_depth_camera(scene, trajectory, config.depth_camera, rng_depth, progress=progress)
        if config.depth_camera is not None
        else []
    )
    rgb_frames = (  # the 10th stream (the 9th is a second walk's): the others draw as before
        simulate_rgb_camera(
            scene,
            trajectory,
            config.rgb_camera,
            np.random.default_rng(np.random.SeedSequence(config.seed).spawn(10)[9]),
            progress=progress,
        )
        if config.rgb_camera is not None
        else []
    )
    summary: dict[str, Any] = {
        "walk": walk,
        "world_from_building": {"x": x0, "y": y0, "yaw_deg": math.degrees(yaw0)},
        "profiler_scans": len(scans),
        "scanner_slices": len(slices),
        "scanner_points": int(sum(len(s) for s in slices)),
        "actuated_scans": len(actuated),
        "joint_states": len(joints),
        "odometry": len(odometry),
        "trajectory_poses": len(trajectory),
    }
    if config.depth_camera is not None:  # a new key only when used: old survey.json unchanged
        summary["depth_frames"] = len(depth_frames)
    if config.rgb_camera is not None:
        summary["rgb_frames"] = len(rgb_frames)
    return SimulatedSurvey(
        config=config,
        gt_trajectory=trajectory,
        gt_rig=gt_rig,
        guess_rig=guess_rig,
        profiler_scans=scans,
        scanner_slices=slices,
        joint_states=joints,
        scene=scene,
        gt_occupancy=occupancy.grid(),
        actuated_scans=actuated,
        odometry=odometry,
        depth_frames=depth_frames,
        rgb_frames=rgb_frames,
        summary=summary,
    )
