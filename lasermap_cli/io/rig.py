"""Rig files: the sensors of a rig, their topics, frames, extrinsics and time offsets.

Schema (YAML), validated by pydantic models with unknown keys refused (file and line named)::

    base_frame: base_link
    sensors:
      profiler:                      # role: profiler | scanner | actuated | camera
        topic: /profiler/scan
        frame: profiler
        translation: [0.10, 0.0, 0.05]     # metres, sensor origin in base_frame
        rotation_rpy_deg: [0.0, 0.0, 0.0]  # roll, pitch, yaw (extrinsic x-y-z), degrees
        time_offset: 0.0                   # seconds added to the sensor's stamps
      scanner: {...}
      actuated:                      # a 2D lidar turned by a motor
        frame: rot_base              # the motor's fixed part; translation/rotation place it
        topic: /tilt/scan
        moving_frame: rot_head       # the part the motor turns (child of the motor's tf link)
        laser_frame: hokuyo          # frame_id of the LaserScan messages
        laser_translation: [0, 0, 0] # the laser on the moving part (T_moving_laser)
        laser_rotation_rpy_deg: [0, 0, 0]
        motion: auto                 # tf | joint | auto (tf when the log has it)
        joint: laser_rotation        # JointState name of the motor angle (rad)
        joint_topic: /joint_states
        joint_axis: [1, 0, 0]        # rotation axis in the mount frame (motion: joint)
        calibrate: [mount, laser]    # the static links `lasermap calibrate` may move

``T_base_sensor`` maps points from the sensor frame into the base frame. For the actuated lidar
a point ``p`` of the laser reaches the base as ``T_base_mount · M(t) · T_moving_laser · p``,
``M(t)`` the motor's transform at the point's time (from ``/tf``, or ``Rot_axis(angle(t))`` from
the JointState).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from numpy.typing import NDArray
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field

from lasermap_cli.errors import ConfigError
from lasermap_cli.geometry.se3 import (
    from_rotation_translation,
    rotation_to_rpy_deg,
    rpy_deg_to_rotation,
)
from lasermap_cli.io.atomic import atomic_write_text

__all__ = [
    "SENSOR_ROLES",
    "Actuation",
    "Rig",
    "SensorMount",
    "read_rig",
    "rig_from_dict",
    "write_rig",
]

F64 = NDArray[np.float64]
Triple = tuple[float, float, float]
MotionSource = Literal["auto", "tf", "joint"]
Link = Literal["mount", "laser"]
#: sensor roles a rig file may name
SENSOR_ROLES = ("actuated", "camera", "profiler", "scanner")


# ---------------------------------------------------------------------------- in memory


def _matrix(translation: Triple, rotation_rpy_deg: Triple) -> F64:
    return from_rotation_translation(rpy_deg_to_rotation(rotation_rpy_deg), translation)


def _pose(T: F64) -> tuple[Triple, Triple]:
    from scipy.spatial.transform import Rotation

    rpy = rotation_to_rpy_deg(Rotation.from_matrix(np.asarray(T)[:3, :3]))
    t = np.asarray(T)[:3, 3]
    return (
        (float(t[0]), float(t[1]), float(t[2])),
        (float(rpy[0]), float(rpy[1]), float(rpy[2])),
    )


@dataclass(frozen=True)
class Actuation:
    """How an actuated 2D lidar turns: ``x_mount = M(t) · T_moving_laser · p``.

    ``moving_frame``/``laser_frame``: the frame the motor turns and the laser's own (None: found
    from the log's tf and messages); ``motion``: where ``M(t)`` comes from (``tf``: the dynamic
    link(s) between the mount frame and ``moving_frame``; ``joint``: ``Rot_axis(angle(t))`` with
    ``joint_axis`` in the mount frame; ``auto``: tf when the log has it); ``calibrate``: the
    static links calibration may move.
    """

    laser_frame: str | None = None
    moving_frame: str | None = None
    laser_translation: Triple = (0.0, 0.0, 0.0)
    laser_rotation_rpy_deg: Triple = (0.0, 0.0, 0.0)
    motion: MotionSource = "auto"
    joint: str | None = None
    joint_topic: str = "/joint_states"
    joint_axis: Triple | None = None
    calibrate: tuple[Link, ...] = ("mount", "laser")

    @property
    def T_moving_laser(self) -> F64:
        """4×4 transform from the laser frame into the moving frame (static)."""
        return _matrix(self.laser_translation, self.laser_rotation_rpy_deg)

    def with_laser_matrix(self, T_moving_laser: F64) -> Actuation:
        """A copy with the laser link replaced."""
        translation, rpy = _pose(T_moving_laser)
        return replace(self, laser_translation=translation, laser_rotation_rpy_deg=rpy)


@dataclass(frozen=True)
class SensorMount:
    """One sensor on the rig: where it is (in the base frame) and where its data is in the log.

    For an actuated lidar ``frame`` and the extrinsic are those of the motor's fixed part and
    ``actuation`` says how the laser turns on it.
    """

    frame: str
    topic: str | None = None
    translation: Triple = (0.0, 0.0, 0.0)
    rotation_rpy_deg: Triple = (0.0, 0.0, 0.0)
    time_offset: float = 0.0
    actuation: Actuation | None = None

    @property
    def T_base_sensor(self) -> F64:
        """4×4 transform from the sensor (mount) frame into the base frame."""
        return _matrix(self.translation, self.rotation_rpy_deg)

    @classmethod
    def from_matrix(cls, frame: str, T_base_sensor: F64, **kwargs: Any) -> SensorMount:
        translation, rpy = _pose(T_base_sensor)
        return cls(frame=frame, translation=translation, rotation_rpy_deg=rpy, **kwargs)

    def with_matrix(self, T_base_sensor: F64) -> SensorMount:
        """A copy with the extrinsic replaced."""
        translation, rpy = _pose(T_base_sensor)
        return replace(self, translation=translation, rotation_rpy_deg=rpy)


@dataclass(frozen=True)
class Rig:
    """Sensors by role (``profiler``, ``scanner``, ``actuated``…) around ``base_frame``."""

    base_frame: str = "base_link"
    sensors: dict[str, SensorMount] = field(default_factory=dict)
    #: a walking carrier pitches the rig forward by this × its gait strength, deg (calibrated;
    #: `semirigid.gait.with_carrier_lean` puts it into a planar trajectory)
    carrier_lean_deg: float = 0.0

    def sensor(self, role: str) -> SensorMount:
        try:
            return self.sensors[role]
        except KeyError as err:
            known = ", ".join(sorted(self.sensors)) or "none"
            raise ConfigError(f"rig has no sensor '{role}' (sensors: {known})") from err

    def with_sensor(self, role: str, mount: SensorMount) -> Rig:
        sensors = dict(self.sensors)
        sensors[role] = mount
        return replace(self, sensors=sensors)

    def to_dict(self) -> dict[str, Any]:
        """The rig as a rig-file document (what `write_rig` writes)."""

        def rounded(values: Triple) -> list[float]:
            return [round(float(v), 9) for v in values]

        sensors: dict[str, Any] = {}
        for role, m in self.sensors.items():
            entry: dict[str, Any] = {"frame": m.frame}
            if m.topic is not None:
                entry["topic"] = m.topic
            entry["translation"] = rounded(m.translation)
            entry["rotation_rpy_deg"] = rounded(m.rotation_rpy_deg)
            entry["time_offset"] = float(m.time_offset)
            if (a := m.actuation) is not None:
                if a.moving_frame is not None:
                    entry["moving_frame"] = a.moving_frame
                if a.laser_frame is not None:
                    entry["laser_frame"] = a.laser_frame
                entry["laser_translation"] = rounded(a.laser_translation)
                entry["laser_rotation_rpy_deg"] = rounded(a.laser_rotation_rpy_deg)
                entry["motion"] = a.motion
                if a.joint is not None:
                    entry["joint"] = a.joint
                entry["joint_topic"] = a.joint_topic
                if a.joint_axis is not None:
                    entry["joint_axis"] = rounded(a.joint_axis)
                entry["calibrate"] = list(a.calibrate)
            sensors[role] = entry
        document: dict[str, Any] = {"base_frame": self.base_frame, "sensors": sensors}
        if self.carrier_lean_deg:
            document["carrier_lean_deg"] = round(float(self.carrier_lean_deg), 6)
        return document


# ---------------------------------------------------------------------------- the file schema


def _three_numbers(value: Any) -> Any:
    """Three finite numbers, or a message that says what was expected and what came."""
    if isinstance(value, (list, tuple)):
        if len(value) != 3:
            raise ValueError(f"expected three numbers, got {len(value)}: {list(value)!r}")
        try:
            numbers = tuple(float(v) for v in value)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"expected three numbers, got {list(value)!r}") from None
        if not all(math.isfinite(v) for v in numbers):
            raise ValueError(f"expected three finite numbers, got {list(value)!r}")
        return numbers
    raise ValueError(f"expected three numbers, got {value!r}")


Vector3 = Annotated[Triple, BeforeValidator(_three_numbers)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SensorEntry(_Strict):
    """One sensor of a rig file (profiler, scanner, camera)."""

    frame: str = Field(min_length=1, description="the sensor's frame (its messages' frame_id)")
    topic: str | None = Field(None, description="the topic of its messages")
    translation: Vector3 = Field((0.0, 0.0, 0.0), description="origin in base_frame, m")
    rotation_rpy_deg: Vector3 = Field(
        (0.0, 0.0, 0.0), description="roll, pitch, yaw (extrinsic x-y-z), degrees"
    )
    time_offset: float = Field(
        0.0, ge=-60.0, le=60.0, description="seconds added to the sensor's stamps"
    )

    def mount(self) -> SensorMount:
        return SensorMount(
            frame=self.frame,
            topic=self.topic,
            translation=self.translation,
            rotation_rpy_deg=self.rotation_rpy_deg,
            time_offset=self.time_offset,
        )


class ActuatedEntry(SensorEntry):
    """An actuated 2D lidar: the motor's fixed part (``frame``) and how the laser turns on it."""

    moving_frame: str | None = Field(None, description="the frame the motor turns")
    laser_frame: str | None = Field(None, description="frame_id of the LaserScan messages")
    laser_translation: Vector3 = Field((0.0, 0.0, 0.0), description="laser in moving_frame, m")
    laser_rotation_rpy_deg: Vector3 = Field((0.0, 0.0, 0.0), description="… its rotation, deg")
    motion: MotionSource = Field("auto", description="tf | joint | auto")
    joint: str | None = Field(None, description="JointState name of the motor angle")
    joint_topic: str = Field("/joint_states", description="topic of the JointState messages")
    joint_axis: Vector3 | None = Field(None, description="rotation axis in the mount frame")
    calibrate: tuple[Link, ...] = Field(("mount", "laser"), description="links to calibrate")

    def mount(self) -> SensorMount:
        axis = self.joint_axis
        if axis is not None:
            norm = math.hypot(*axis)  # no overflow for components beyond 1e154
            if norm < 1e-9:
                raise ConfigError("joint_axis must not be zero")
            axis = (axis[0] / norm, axis[1] / norm, axis[2] / norm)
        return replace(
            super().mount(),
            actuation=Actuation(
                laser_frame=self.laser_frame,
                moving_frame=self.moving_frame,
                laser_translation=self.laser_translation,
                laser_rotation_rpy_deg=self.laser_rotation_rpy_deg,
                motion=self.motion,
                joint=self.joint,
                joint_topic=self.joint_topic,
                joint_axis=axis,
                calibrate=tuple(dict.fromkeys(self.calibrate)),
            ),
        )


class RigFile(_Strict):
    """The top level of a rig file."""

    base_frame: str = Field("base_link", min_length=1, description="the rig body's frame")
    sensors: Annotated[
        dict[str, dict[str, Any]], BeforeValidator(lambda v: {} if v is None else v)
    ] = Field(default_factory=dict, description="the sensors by role")
    carrier_lean_deg: float = Field(
        0.0,
        ge=-10.0,
        le=10.0,
        description="forward lean of a walking carrier at full gait, deg (lasermap calibrate "
        "--params …,lean writes it)",
    )


def rig_from_dict(
    data: Any, *, source: str = "rig", lines: dict[tuple[str, ...], int] | None = None
) -> Rig:
    """Validate a parsed rig document; the first problem is a `ConfigError` naming the key
    (and its line when ``lines`` has it)."""
    from lasermap_cli.config.base import quoted, validate

    if not isinstance(data, dict):
        raise ConfigError(f"{source}: a rig file is a mapping with 'base_frame' and 'sensors'")
    top = validate(RigFile, data, source=source, lines=lines, noun="key")
    sensors: dict[str, SensorMount] = {}
    for role, entry in top.sensors.items():
        where = ("sensors", str(role))
        if role not in SENSOR_ROLES:
            line = (lines or {}).get(where)
            raise ConfigError(
                f"{source}{f':{line}' if line else ''}: unknown sensor role {quoted(str(role))} "
                f"(known: {', '.join(SENSOR_ROLES)})"
            )
        model: type[SensorEntry] = ActuatedEntry if role == "actuated" else SensorEntry
        parsed = validate(model, entry, source=source, lines=lines, prefix=where, noun="key")
        try:
            sensors[str(role)] = parsed.mount()
        except ConfigError as err:
            line = (lines or {}).get(where)
            raise ConfigError(
                f"{source}{f':{line}' if line else ''}: sensors.{role}: {err}"
            ) from err
    return Rig(base_frame=top.base_frame, sensors=sensors, carrier_lean_deg=top.carrier_lean_deg)


def read_rig(path: str | os.PathLike[str]) -> Rig:
    """Read and validate a rig YAML file (errors name the file, line and key)."""
    from lasermap_cli.config.base import load_yaml_with_lines

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"rig file not found: {path}")
    data, lines = load_yaml_with_lines(path, what="rig file")
    return rig_from_dict(data, source=str(path), lines=lines)


def write_rig(path: str | os.PathLike[str], rig: Rig, *, header: str = "") -> Path:
    """Write ``rig`` as YAML (same schema as `read_rig` reads), atomically."""
    text = yaml.safe_dump(rig.to_dict(), sort_keys=False, default_flow_style=None)
    prefix = "".join(f"# {line}\n" for line in header.splitlines())
    return atomic_write_text(path, prefix + text)
