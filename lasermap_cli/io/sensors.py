"""One resolver for the sensors of a log: topic, kind, frame chain and prior mount of each.

Every stage asks `resolve_sensors` instead of working out its inputs itself. From the log (its
topics, the tf tree — static and dynamic, chains of any length — and its JointStates) and an
optional rig file it finds:

- the **profiler** (LaserScan on a static frame): its topic and ``T_base_profiler`` (rig file,
  else the log's tf, else the base frame itself, with a warning);
- the **3D sensor**: a PointCloud2 scanner with ``T_base_scanner`` (rig, else tf), or an
  **actuated 2D lidar**, whose points reach the base as
  ``T_base_mount · M(t) · T_moving_laser · p``. ``M(t)`` is the motor: the dynamic ``/tf``
  link(s) between the mount frame and the frame they turn (found in the tree, anywhere in the
  chain from the base to the laser), or ``Rot_axis(angle(t))`` of a JointState (the joint named
  in the rig file, or the log's single moving joint), or both — then they must agree, and the
  resolver says so when they do not;
- the **odometry** prior of slam2d (a nav_msgs/Odometry topic, or the ``/tf`` chain odom →
  base).

A transform that neither the rig file nor the log provides is one error type, `SensorError`,
with one message shape that names the two frames and what to pass.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from lasermap_cli.errors import LogError
from lasermap_cli.geometry.se3 import axis_rotation_matrices, from_rotation_translation
from lasermap_cli.io.logs import (
    JOINT_STATE,
    LASER_SCAN,
    ODOMETRY,
    POINT_CLOUD2,
    Log,
    detect_topics,
    open_log,
)
from lasermap_cli.io.records import JointStateSample
from lasermap_cli.io.rig import Actuation, Rig, SensorMount, read_rig
from lasermap_cli.io.tf import TransformBuffer

__all__ = [
    "JointMotion",
    "JointTrack",
    "Motion",
    "OdometrySource",
    "ResolvedProfiler",
    "ResolvedScanner",
    "SensorError",
    "SensorOptions",
    "SensorSet",
    "TfMotion",
    "resolve_odometry",
    "resolve_sensors",
]

logger = logging.getLogger(__name__)

F64 = NDArray[np.float64]
#: disagreement between a /tf motor link and its JointState above which the resolver warns, deg
AGREEMENT_DEG = 0.5
#: a joint whose position moves by less than this over the log is not a motor, rad
MOVING_JOINT_RAD = 0.05


class SensorError(LogError):
    """A sensor's transform, topic or motion is in neither the rig file nor the log."""


def missing_transform(log: Log, parent: str, child: str, role: str) -> SensorError:
    """The one message of a transform nobody provides."""
    return SensorError(
        f"{log.path.name}: no transform {parent} → {child or '?'} for the {role}: the log's tf "
        f"does not link them and no rig file names it; pass --rig with a '{role}' sensor "
        "(see configs/rigs/)"
    )


# ---------------------------------------------------------------------------- options


@dataclass(frozen=True)
class SensorOptions:
    """What the user chose: a rig file and topics (None: the rig file's, else detected)."""

    rig: Path | None = None
    profiler_topic: str | None = None
    scanner_topic: str | None = None


# ---------------------------------------------------------------------------- motor motion


@dataclass(frozen=True)
class JointTrack:
    """One joint's position over time (rad, unwrapped), interpolated linearly."""

    times: F64
    positions: F64

    @classmethod
    def from_samples(cls, samples: list[JointStateSample], joint: str) -> JointTrack:
        times: list[float] = []
        positions: list[float] = []
        for s in samples:
            if joint in s.names:
                value = float(s.positions[s.names.index(joint)])
                if math.isfinite(value):
                    times.append(s.stamp)
                    positions.append(value)
        if not times:
            raise SensorError(f"no joint state carries the joint '{joint}'")
        t = np.asarray(times, dtype=np.float64)
        order = np.argsort(t, kind="stable")
        t, p = t[order], np.asarray(positions, dtype=np.float64)[order]
        unique = np.concatenate([[True], np.diff(t) > 0])
        # a spinning joint reports angles wrapped to ±π: unwrap before interpolating
        return cls(t[unique], np.unwrap(p[unique]))

    @property
    def start(self) -> float:
        return float(self.times[0])

    @property
    def end(self) -> float:
        return float(self.times[-1])

    def at(self, times: F64) -> F64:
        """Joint angle at ``times`` (linear; times outside are clamped — callers drop them)."""
        return np.interp(times, self.times, self.positions)


@dataclass(frozen=True)
class TfMotion:
    """``M(t) = T_mount_moving(t)`` from the log's tf (the dynamic link(s) between them)."""

    tf: TransformBuffer
    mount_frame: str
    moving_frame: str
    start: float
    end: float
    source: Literal["tf"] = "tf"

    def matrices(self, times: F64) -> F64:
        """(N, 4, 4) ``M`` at ``times`` (inside [start, end])."""
        t = np.clip(np.asarray(times, dtype=np.float64), self.start, self.end)
        return self.tf.lookup_many(self.mount_frame, self.moving_frame, t)

    def describe(self) -> str:
        return f"/tf {self.mount_frame} → {self.moving_frame}"


@dataclass(frozen=True)
class JointMotion:
    """``M(t) = Rot_axis(angle(t))`` from a JointState (the mount frame is the joint's)."""

    track: JointTrack
    joint: str
    topic: str
    axis: tuple[float, float, float]
    source: Literal["joint"] = "joint"

    @property
    def start(self) -> float:
        return self.track.start

    @property
    def end(self) -> float:
        return self.track.end

    def matrices(self, times: F64) -> F64:
        return axis_rotation_matrices(self.axis, self.track.at(np.asarray(times, np.float64)))

    def with_axis(self, axis: tuple[float, float, float]) -> JointMotion:
        return replace(self, axis=axis)

    def describe(self) -> str:
        return f"joint '{self.joint}' on {self.topic} about {list(self.axis)}"


Motion = TfMotion | JointMotion


# ---------------------------------------------------------------------------- resolved sensors


@dataclass(frozen=True)
class ResolvedProfiler:
    """The horizontal profiler: topic, message frame and prior mount (``T_base_profiler``)."""

    topic: str
    frame: str
    mount: SensorMount
    source: Literal["rig", "tf", "base"]
    messages: int


@dataclass(frozen=True)
class ResolvedScanner:
    """The 3D sensor: a PointCloud2 scanner (``kind`` pointcloud2) or an actuated 2D lidar
    (``kind`` laserscan, with ``motion`` and ``T_moving_laser``). ``mount`` is the prior
    ``T_base_mount``; for the actuated lidar its ``actuation`` holds the resolved chain.
    ``axis_known`` is False when a JointState's axis came from neither the rig nor the tf
    (calibration then detects it)."""

    role: Literal["scanner", "actuated"]
    topic: str
    kind: Literal["pointcloud2", "laserscan"]
    frame: str
    mount: SensorMount
    messages: int
    source: Literal["rig", "tf"]
    motion: Motion | None = None
    T_moving_laser: F64 | None = None
    axis_known: bool = True
    notes: tuple[str, ...] = ()

    @property
    def T_base_mount(self) -> F64:
        return self.mount.T_base_sensor

    @property
    def time_offset(self) -> float:
        return self.mount.time_offset

    def with_mount(self, mount: SensorMount) -> ResolvedScanner:
        """The same sensor with another mount (e.g. calibrated); for an actuated lidar the
        mount's actuation also replaces the laser link and the joint axis."""
        scanner = replace(self, mount=mount)
        a = mount.actuation
        if self.kind == "laserscan" and a is not None:
            motion = self.motion
            if isinstance(motion, JointMotion) and a.joint_axis is not None:
                motion = motion.with_axis(a.joint_axis)
            scanner = replace(
                scanner,
                T_moving_laser=a.T_moving_laser,
                motion=motion,
                axis_known=self.axis_known or a.joint_axis is not None,
            )
        return scanner

    def describe(self) -> str:
        if self.motion is None:
            return f"{self.topic} (PointCloud2, frame {self.frame})"
        return f"{self.topic} (LaserScan on a motor: {self.motion.describe()})"


@dataclass(frozen=True)
class SensorSet:
    """The sensors a stage works with, resolved once."""

    base_frame: str
    profiler: ResolvedProfiler | None
    scanner: ResolvedScanner | None
    rig_file: Rig | None = None
    notes: tuple[str, ...] = field(default=())

    def require_profiler(self) -> ResolvedProfiler:
        if self.profiler is None:
            raise SensorError("no profiler (LaserScan) topic resolved")
        return self.profiler

    def require_scanner(self) -> ResolvedScanner:
        if self.scanner is None:
            raise SensorError("no 3D sensor (PointCloud2 or actuated LaserScan) resolved")
        return self.scanner

    def rig(self) -> Rig:
        """Every sensor as resolved, as a rig (the rig file's other sensors kept): what
        calibration writes back with its own sensor replaced."""
        rig = self.rig_file if self.rig_file is not None else Rig(base_frame=self.base_frame)
        if self.profiler is not None and self.profiler.source != "base":
            rig = rig.with_sensor("profiler", self.profiler.mount)
        if self.scanner is not None:
            rig = rig.with_sensor(self.scanner.role, self.scanner.mount)
        return rig


Need = Literal["required", "optional", "ignore"]


def check_topics(log_path: Path, options: SensorOptions) -> None:
    """That the topics ``options`` names are in the log with a sensor's message type (a
    `LogError` otherwise), before a run starts its work."""
    with open_log(log_path) as log:
        if options.profiler_topic is not None:
            log.topic(options.profiler_topic, LASER_SCAN)
        if options.scanner_topic is not None:
            log.topic(options.scanner_topic, (POINT_CLOUD2, LASER_SCAN))


def resolve_sensors(
    log: Log,
    options: SensorOptions = SensorOptions(),
    *,
    profiler: Need | bool = True,
    scanner: Need | bool = True,
) -> SensorSet:
    """Resolve the profiler and/or the 3D sensor of ``log`` (see the module docstring).

    Each of ``profiler`` and ``scanner`` is ``required`` (True: a missing one is an error),
    ``optional`` (resolved when the log has one) or ``ignore`` (False).
    """
    need_profiler = _need(profiler)
    need_scanner = _need(scanner)
    rig = read_rig(options.rig) if options.rig is not None else None
    base = rig.base_frame if rig is not None else "base_link"
    profiler_topic = options.profiler_topic
    if profiler_topic is None and rig is not None and "profiler" in rig.sensors:
        profiler_topic = rig.sensors["profiler"].topic
    scanner_topic = options.scanner_topic
    rig_scanner = _rig_scanner(rig)
    if scanner_topic is None and rig_scanner is not None:
        scanner_topic = rig_scanner[1].topic
    detected = detect_topics(
        log,
        profiler_topic=profiler_topic if need_profiler != "ignore" else None,
        scanner_topic=scanner_topic if need_scanner != "ignore" else None,
        require_profiler=need_profiler == "required",
        require_scanner=need_scanner == "required",
    )
    resolved_profiler = None
    if need_profiler != "ignore" and detected.profiler is not None:
        resolved_profiler = _profiler(
            log, rig, base, detected.profiler, detected.frames, quiet=need_profiler == "optional"
        )
    resolved_scanner = None
    if need_scanner != "ignore" and detected.scanner is not None:
        frame = detected.frames.get(detected.scanner, "")
        count = log.topics()[detected.scanner].count
        sensor_frames = set(detected.frames.values())
        if detected.scanner_kind == "pointcloud2":
            resolved_scanner = _cloud_scanner(log, rig, base, detected.scanner, frame, count)
        else:
            resolved_scanner = _actuated(
                log, rig, base, detected.scanner, frame, count, sensor_frames
            )
    return SensorSet(base, resolved_profiler, resolved_scanner, rig)


def _need(value: Need | bool) -> Need:
    if value is True:
        return "required"
    if value is False:
        return "ignore"
    return value


def _rig_scanner(rig: Rig | None) -> tuple[str, SensorMount] | None:
    if rig is None:
        return None
    for role in ("scanner", "actuated"):
        if role in rig.sensors:
            return role, rig.sensors[role]
    return None


def _profiler(
    log: Log, rig: Rig | None, base: str, topic: str, frames: dict[str, str], *, quiet: bool
) -> ResolvedProfiler:
    frame = frames.get(topic, "")
    count = log.topics()[topic].count
    if rig is not None and "profiler" in rig.sensors:
        mount = replace(rig.sensors["profiler"], topic=topic)
        return ResolvedProfiler(topic, frame, mount, "rig", count)
    T = log.extrinsic(base, frame)
    if T is not None:
        return ResolvedProfiler(
            topic, frame, SensorMount.from_matrix(frame, T, topic=topic), "tf", count
        )
    if not quiet:
        logger.warning(
            "no transform %s → %s in the log and no rig file: the profiler's frame is taken as "
            "the base (its mount only places the map; pass --rig to set it)",
            base,
            frame or "?",
        )
    return ResolvedProfiler(topic, frame, SensorMount(frame or base, topic=topic), "base", count)


def _cloud_scanner(
    log: Log, rig: Rig | None, base: str, topic: str, frame: str, count: int
) -> ResolvedScanner:
    if rig is not None and "scanner" in rig.sensors:
        mount = replace(rig.sensors["scanner"], topic=topic)
        return ResolvedScanner("scanner", topic, "pointcloud2", frame, mount, count, "rig")
    T = log.extrinsic(base, frame)
    if T is None:
        raise missing_transform(log, base, frame, "scanner")
    mount = SensorMount.from_matrix(frame, T, topic=topic)
    return ResolvedScanner("scanner", topic, "pointcloud2", frame, mount, count, "tf")


# ---------------------------------------------------------------------------- actuated lidar


@dataclass(frozen=True)
class _TfChain:
    """What the tf tree says about the laser's chain: the motor's frames, the laser link."""

    mount_frame: str
    moving_frame: str
    T_moving_laser: F64
    motion: TfMotion | None


def _tf_chain(tf: TransformBuffer, base: str, laser: str) -> _TfChain | None:
    """The dynamic link(s) on the tf path from ``base`` down to ``laser``; None when there is
    none (or the laser is not below the base)."""
    if laser not in tf.frames or base not in tf.frames:
        return None
    try:
        edges = tf.edges_down(base, laser)
    except LogError:
        return None
    dynamic = [i for i, (p, c) in enumerate(edges) if tf.is_dynamic_edge(p, c)]
    if not dynamic:
        return None
    mount, moving = edges[dynamic[0]][0], edges[dynamic[-1]][1]
    spans = [tf.dynamic_edges()[edges[i]] for i in dynamic]
    start, end = max(s[1] for s in spans), min(s[2] for s in spans)
    T_ml = tf.lookup(moving, laser) if moving != laser else np.eye(4)
    return _TfChain(mount, moving, T_ml, TfMotion(tf, mount, moving, start, end))


def _joint_topic(log: Log, wanted: str | None) -> str | None:
    """The JointState topic: ``wanted`` when the log has it, else the log's only one."""
    topics = log.topics_of_type(JOINT_STATE)
    if wanted is not None and wanted in topics:
        return wanted
    return topics[0] if len(topics) == 1 else None


def _moving_joints(samples: list[JointStateSample]) -> list[str]:
    """Joints whose position changes by more than `MOVING_JOINT_RAD` over the samples."""
    lo: dict[str, float] = {}
    hi: dict[str, float] = {}
    for s in samples:
        for name, value in zip(s.names, s.positions, strict=False):
            if math.isfinite(value):
                lo[name] = min(lo.get(name, value), value)
                hi[name] = max(hi.get(name, value), value)
    return sorted(n for n in lo if hi[n] - lo[n] > MOVING_JOINT_RAD)


def _joint_motion(
    log: Log, actuation: Actuation | None, axis: tuple[float, float, float] | None
) -> JointMotion | None:
    """The JointState motion the rig names, else the log's single moving joint (None: no
    JointState topic, or no moving joint)."""
    topic = _joint_topic(log, actuation.joint_topic if actuation is not None else None)
    if topic is None:
        return None
    samples = list(log.joint_states(topic))
    name = actuation.joint if actuation is not None else None
    if name is None:
        moving = _moving_joints(samples)
        if not moving:
            return None
        if len(moving) > 1:
            raise SensorError(
                f"{log.path.name}: several joints move on {topic} ({', '.join(moving)}); name the "
                "motor's in a rig file (sensors.actuated.joint)"
            )
        name = moving[0]
    track = JointTrack.from_samples(samples, name)
    return JointMotion(track, name, topic, axis or (1.0, 0.0, 0.0))


def _tf_axis(motion: TfMotion) -> tuple[float, float, float] | None:
    """The motor's axis in the mount frame from the tf samples (rotation between the samples'
    ends); None when the link barely turns."""
    times = np.linspace(motion.start, motion.end, 64)
    R = Rotation.from_matrix(motion.matrices(times)[:, :3, :3])
    rotvecs = (R[0].inv() * R).as_rotvec()
    # the axis of each relative rotation, signed consistently, weighted by the angle
    big = np.linalg.norm(rotvecs, axis=1) > math.radians(5.0)
    if not np.any(big):
        return None
    v = rotvecs[big]
    u, _, _ = np.linalg.svd(v.T @ v)
    axis = u[:, 0]
    return (float(axis[0]), float(axis[1]), float(axis[2]))


def _agreement_deg(tf_motion: TfMotion, joint: JointMotion, axis: F64) -> float:
    """RMS difference (deg) between the tf link's angle about ``axis`` and the joint's, after
    the best sign and constant offset (a joint's zero may differ from the link's)."""
    lo, hi = max(tf_motion.start, joint.start), min(tf_motion.end, joint.end)
    if hi <= lo:
        return math.inf
    times = np.linspace(lo, hi, 400)
    R = Rotation.from_matrix(tf_motion.matrices(times)[:, :3, :3])
    angle_tf = np.unwrap((R[0].inv() * R).as_rotvec() @ axis)
    angle_joint = joint.track.at(times) - joint.track.at(times[:1])
    best = math.inf
    for sign in (1.0, -1.0):
        d = angle_tf - sign * angle_joint
        d -= np.median(d)
        best = min(best, float(np.degrees(np.sqrt(np.mean(d**2)))))
    return best


def _mount_candidates(tf: TransformBuffer, base: str, sensor_frames: set[str]) -> list[str]:
    """Frames under the base with nothing below them that no message names: where a motor
    whose link is not on /tf can sit."""
    out: list[str] = []
    stack = [base]
    while stack:
        frame = stack.pop()
        children = tf.children(frame)
        if not children and frame != base and frame not in sensor_frames:
            out.append(frame)
        stack.extend(children)
    return sorted(out)


def _actuated(
    log: Log,
    rig: Rig | None,
    base: str,
    topic: str,
    laser: str,
    count: int,
    sensor_frames: set[str],
) -> ResolvedScanner:
    """The actuated lidar (see the module docstring); the rig file's entry wins where it
    speaks, the tf tree and the JointStates fill in the rest."""
    entry = rig.sensors.get("actuated") if rig is not None else None
    actuation = entry.actuation if entry is not None else None
    tf = log.tf()
    notes: list[str] = []
    if actuation is not None and actuation.laser_frame and actuation.laser_frame != laser:
        notes.append(
            f"the rig's laser_frame {actuation.laser_frame!r} differs from the messages' {laser!r}"
        )
    wanted = actuation.motion if actuation is not None else "auto"
    chain = _tf_chain(tf, base, laser) if wanted in ("auto", "tf") else None
    if wanted == "tf" and chain is None:
        raise SensorError(
            f"{log.path.name}: the rig asks for the motor on /tf, but no dynamic tf link lies "
            f"between {base} and {laser}"
        )
    # the motor's frames: the rig's, else the tf chain's, else from the tree around the laser
    mount_frame = entry.frame if entry is not None else (chain.mount_frame if chain else None)
    moving_frame = (actuation.moving_frame if actuation is not None else None) or (
        chain.moving_frame if chain else None
    )
    axis: tuple[float, float, float] | None = actuation.joint_axis if actuation else None
    if chain is not None and chain.motion is not None and mount_frame != chain.mount_frame:
        # the rig's mount frame above the tf motor: the static links between belong to M(t)
        if mount_frame not in tf.frames or chain.mount_frame not in {
            c for _, c in tf.edges_down(base, chain.mount_frame)
        } | {base}:
            raise SensorError(
                f"{log.path.name}: the rig's actuated frame {mount_frame!r} is not above the "
                f"motor's tf link {chain.mount_frame} → {chain.moving_frame}; name "
                f"{chain.mount_frame!r} (or a frame above it) in the rig file"
            )
        chain = replace(
            chain,
            mount_frame=str(mount_frame),
            motion=replace(chain.motion, mount_frame=str(mount_frame)),
        )
    tf_motion = chain.motion if chain is not None else None
    if tf_motion is not None and axis is None:
        axis = _tf_axis(tf_motion)
    joint = None
    if wanted in ("auto", "joint") or (actuation is not None and actuation.joint is not None):
        joint = _joint_motion(log, actuation, axis)
    if tf_motion is None and joint is None:
        raise SensorError(
            f"{log.path.name}: nothing turns the actuated lidar {laser!r} on {topic}: no dynamic "
            f"/tf link between {base} and {laser} and no moving joint on a JointState topic; "
            "pass --rig with an 'actuated' sensor naming its joint"
        )
    if tf_motion is not None and joint is not None and axis is not None:
        disagreement = _agreement_deg(tf_motion, joint, np.asarray(axis))
        if disagreement > AGREEMENT_DEG:
            note = (
                f"the motor on {tf_motion.describe()} and joint '{joint.joint}' on {joint.topic} "
                f"disagree by {disagreement:.2f}° RMS; the {'tf' if wanted != 'joint' else 'joint'}"
                " is used"
            )
            logger.warning("%s", note)
            notes.append(note)
        else:
            notes.append(
                f"the motor on {tf_motion.describe()} and joint '{joint.joint}' agree "
                f"({disagreement:.3f}° RMS)"
            )
    motion: Motion
    if wanted == "joint" or tf_motion is None:
        if joint is None:
            raise SensorError(
                f"{log.path.name}: the rig asks for the motor's JointState, but no JointState "
                "topic carries a moving joint"
            )
        motion = joint
        if mount_frame is None:
            mount_frame, moving_frame = _joint_frames(log, tf, base, laser, sensor_frames)
        moving_frame = moving_frame or laser
    else:
        motion = tf_motion
        assert mount_frame is not None and moving_frame is not None
    # the laser on the moving part: the rig's when it names the chain, else the tf's
    if actuation is not None and actuation.moving_frame is not None:
        T_moving_laser = actuation.T_moving_laser
    elif moving_frame != laser and tf.can_transform(moving_frame, laser):
        T_moving_laser = tf.lookup(moving_frame, laser)
    else:
        T_moving_laser = np.eye(4)
    if entry is not None:
        T_base_mount = entry.T_base_sensor
        source: Literal["rig", "tf"] = "rig"
    else:
        found = log.extrinsic(base, mount_frame) if mount_frame != base else np.eye(4)
        if found is None:
            raise missing_transform(log, base, mount_frame, "actuated lidar's motor")
        T_base_mount, source = found, "tf"
    resolved_actuation = Actuation(
        laser_frame=laser,
        moving_frame=moving_frame if moving_frame != laser else None,
        motion=motion.source,
        joint=joint.joint if joint is not None else None,
        joint_topic=joint.topic if joint is not None else "/joint_states",
        joint_axis=axis,
        calibrate=actuation.calibrate if actuation is not None else ("mount", "laser"),
    ).with_laser_matrix(T_moving_laser)
    mount = SensorMount.from_matrix(
        str(mount_frame),
        T_base_mount,
        topic=topic,
        time_offset=entry.time_offset if entry is not None else 0.0,
        actuation=resolved_actuation,
    )
    return ResolvedScanner(
        "actuated",
        topic,
        "laserscan",
        laser,
        mount,
        count,
        source,
        motion=motion,
        T_moving_laser=T_moving_laser,
        axis_known=axis is not None,
        notes=tuple(notes),
    )


def _joint_frames(
    log: Log, tf: TransformBuffer, base: str, laser: str, sensor_frames: set[str]
) -> tuple[str, str]:
    """Mount and moving frame of a motor known only from its JointState: the laser's tree hangs
    below the motor (its root is the moving part) and the motor sits on the single frame under
    the base with nothing below it; a laser linked statically to the base turns about its own
    frame."""
    if laser in tf.frames and base in tf.frames and tf.can_transform(base, laser):
        return laser, laser
    moving = tf.root(laser) if laser in tf.frames else laser
    candidates = _mount_candidates(tf, base, sensor_frames) if base in tf.frames else []
    if len(candidates) == 1:
        return candidates[0], moving
    listed = ", ".join(candidates) or "none"
    raise SensorError(
        f"{log.path.name}: cannot tell which frame the motor of {laser!r} sits on (candidates: "
        f"{listed}); name it in a rig file (sensors.actuated.frame)"
    )


# ---------------------------------------------------------------------------- odometry


@dataclass(frozen=True)
class OdometrySource:
    """Poses of an odometry body frame in the odometry frame: ``T_odom_body`` at ``times``, and
    ``T_body_base`` (static) that moves them to the base frame."""

    source: str
    times: F64
    T_odom_body: F64
    T_body_base: F64


def resolve_odometry(log: Log, topic: str | None, base_frame: str) -> OdometrySource | None:
    """``topic`` (nav_msgs/Odometry), else the log's only Odometry topic, else a dynamic /tf
    chain ``odom`` → ``base_frame`` (REP 105 frame names; sampled at 50 Hz); None when the log
    has none (several Odometry topics and none named: a warning, and none)."""
    if topic is None:
        topics = log.topics_of_type(ODOMETRY)
        if len(topics) > 1:
            logger.warning(
                "several odometry topics (%s): none used; pick one with --odometry-topic",
                ", ".join(topics),
            )
            return None
        topic = topics[0] if topics else None
    if topic is not None:
        log.topic(topic, ODOMETRY)
        samples = list(log.odometry(topic))
        if len(samples) < 2:
            raise SensorError(f"odometry topic {topic} holds {len(samples)} message(s)")
        child = samples[0].child_frame or base_frame
        T_body_base = np.eye(4)
        if child != base_frame:
            tf = log.tf()
            if not tf.can_transform(child, base_frame):
                raise SensorError(
                    f"odometry {topic} is of frame {child!r}, which tf does not link to "
                    f"{base_frame!r}"
                )
            T_body_base = tf.lookup(child, base_frame, samples[0].stamp)
        times = np.array([s.stamp for s in samples], np.float64)
        rotation = Rotation.from_quat(np.array([s.rotation_xyzw for s in samples]))
        T = from_rotation_translation(rotation, np.array([s.translation for s in samples]))
        return OdometrySource(topic, times, T, T_body_base)
    tf = log.tf()
    edge = next((v for (parent, _), v in tf.dynamic_edges().items() if parent == "odom"), None)
    if edge is None or not tf.can_transform("odom", base_frame) or tf.is_static("odom", base_frame):
        return None
    times = np.arange(edge[1], edge[2], 0.02)
    if len(times) < 2:
        return None
    T = tf.lookup_many("odom", base_frame, times)
    return OdometrySource(f"/tf odom → {base_frame}", times, T, np.eye(4))
