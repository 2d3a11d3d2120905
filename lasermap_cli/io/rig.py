"""Rig files: the sensors of a rig, their topics, frames, extrinsics and time offsets.

Schema (YAML)::

    base_frame: base_link
    sensors:
      profiler:                      # role: profiler | scanner | actuated | camera
        topic: /profiler/scan
        frame: profiler
        translation: [0.10, 0.0, 0.05]     # metres, sensor origin in base_frame
        rotation_rpy_deg: [0.0, 0.0, 0.0]  # roll, pitch, yaw (extrinsic x-y-z), degrees
        time_offset: 0.0                   # seconds added to the sensor's stamps
      scanner: {...}

``T_base_sensor`` maps points from the sensor frame into the base frame.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from lasermap_cli.errors import ConfigError
from lasermap_cli.geometry.se3 import (
    from_rotation_translation,
    rotation_to_rpy_deg,
    rpy_deg_to_rotation,
)
from lasermap_cli.io.atomic import atomic_write_text

__all__ = ["Rig", "SensorMount", "read_rig", "write_rig"]


@dataclass(frozen=True)
class SensorMount:
    """One sensor on the rig: where it is (in the base frame) and where its data is in the log."""

    frame: str
    topic: str | None = None
    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation_rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    time_offset: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def T_base_sensor(self) -> NDArray[np.float64]:
        """4×4 transform from the sensor frame into the base frame."""
        return from_rotation_translation(
            rpy_deg_to_rotation(self.rotation_rpy_deg), self.translation
        )

    @classmethod
    def from_matrix(
        cls, frame: str, T_base_sensor: NDArray[np.float64], **kwargs: Any
    ) -> SensorMount:
        from scipy.spatial.transform import Rotation

        rpy = rotation_to_rpy_deg(Rotation.from_matrix(T_base_sensor[:3, :3]))
        t = T_base_sensor[:3, 3]
        return cls(
            frame=frame,
            translation=(float(t[0]), float(t[1]), float(t[2])),
            rotation_rpy_deg=(float(rpy[0]), float(rpy[1]), float(rpy[2])),
            **kwargs,
        )

    def with_matrix(self, T_base_sensor: NDArray[np.float64]) -> SensorMount:
        """A copy with the extrinsic replaced."""
        moved = SensorMount.from_matrix(self.frame, T_base_sensor)
        return replace(self, translation=moved.translation, rotation_rpy_deg=moved.rotation_rpy_deg)


@dataclass(frozen=True)
class Rig:
    """Sensors by role (``profiler``, ``scanner``, ``actuated``…) around ``base_frame``."""

    base_frame: str = "base_link"
    sensors: dict[str, SensorMount] = field(default_factory=dict)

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
        sensors: dict[str, Any] = {}
        for role, m in self.sensors.items():
            entry: dict[str, Any] = {"frame": m.frame}
            if m.topic is not None:
                entry["topic"] = m.topic
            entry["translation"] = [round(float(v), 9) for v in m.translation]
            entry["rotation_rpy_deg"] = [round(float(v), 9) for v in m.rotation_rpy_deg]
            entry["time_offset"] = float(m.time_offset)
            entry.update(m.extra)
            sensors[role] = entry
        return {"base_frame": self.base_frame, "sensors": sensors}


def _triple(value: Any, what: str) -> tuple[float, float, float]:
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{what} must be three numbers, got {value!r}") from err
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ConfigError(f"{what} must be three finite numbers, got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def rig_from_dict(data: Any, *, source: str = "rig") -> Rig:
    """Validate a parsed rig document."""
    if not isinstance(data, dict) or not isinstance(data.get("sensors", {}), dict):
        raise ConfigError(f"{source}: a rig file is a mapping with 'base_frame' and 'sensors'")
    sensors: dict[str, SensorMount] = {}
    for role, entry in (data.get("sensors") or {}).items():
        if not isinstance(entry, dict) or "frame" not in entry:
            raise ConfigError(f"{source}: sensor '{role}' needs at least a 'frame'")
        known = {"frame", "topic", "translation", "rotation_rpy_deg", "time_offset"}
        try:
            time_offset = float(entry.get("time_offset", 0.0))
        except (TypeError, ValueError) as err:
            raise ConfigError(f"{source}: sensors.{role}.time_offset must be a number") from err
        sensors[str(role)] = SensorMount(
            frame=str(entry["frame"]),
            topic=None if entry.get("topic") is None else str(entry["topic"]),
            translation=_triple(
                entry.get("translation", [0, 0, 0]), f"{source}: sensors.{role}.translation"
            ),
            rotation_rpy_deg=_triple(
                entry.get("rotation_rpy_deg", [0, 0, 0]),
                f"{source}: sensors.{role}.rotation_rpy_deg",
            ),
            time_offset=time_offset,
            extra={k: v for k, v in entry.items() if k not in known},
        )
    return Rig(base_frame=str(data.get("base_frame", "base_link")), sensors=sensors)


def read_rig(path: str | os.PathLike[str]) -> Rig:
    """Read and validate a rig YAML file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"rig file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML ({err.__class__.__name__})") from err
    return rig_from_dict(data, source=str(path))


def write_rig(path: str | os.PathLike[str], rig: Rig, *, header: str = "") -> Path:
    """Write ``rig`` as YAML (same schema as `read_rig` reads), atomically."""
    text = yaml.safe_dump(rig.to_dict(), sort_keys=False, default_flow_style=None)
    prefix = "".join(f"# {line}\n" for line in header.splitlines())
    return atomic_write_text(path, prefix + text)
