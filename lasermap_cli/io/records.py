"""Typed, numpy-backed records of the sensor messages lasermap uses.

Decoders in `lasermap_cli.io.messages` build them from ROS messages; the simulator builds
them directly. Times are log time in seconds, float64.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ImuSample",
    "JointStateSample",
    "LaserScan",
    "OdometrySample",
    "PointSlice",
    "TransformSample",
]


@dataclass(frozen=True)
class LaserScan:
    """One ``sensor_msgs/LaserScan``. Beam i points at ``angle_min + i·angle_increment`` (rad)
    in the scan frame's xy plane and was measured at ``stamp + i·time_increment`` (the log
    decoder makes ``angle_increment`` positive, `counter_clockwise`; ``time_increment`` is then
    negative for a scanner that turns clockwise).
    Invalid returns (inf, NaN, outside [range_min, range_max]) are kept as they came.
    """

    stamp: float
    frame_id: str
    angle_min: float
    angle_increment: float
    time_increment: float
    scan_time: float
    range_min: float
    range_max: float
    ranges: NDArray[np.float32]
    intensities: NDArray[np.float32] = field(default_factory=lambda: np.zeros(0, np.float32))

    def message_fields(self) -> dict[str, Any]:
        """The ``sensor_msgs/LaserScan`` fields besides the header (for writing it back)."""
        n = len(self.ranges)
        return {
            "angle_min": self.angle_min,
            "angle_max": self.angle_min + self.angle_increment * (n - 1),
            "angle_increment": self.angle_increment,
            "time_increment": self.time_increment,
            "scan_time": self.scan_time,
            "range_min": self.range_min,
            "range_max": self.range_max,
            "ranges": np.asarray(self.ranges, dtype=np.float32),
            "intensities": np.asarray(self.intensities, dtype=np.float32),
        }

    def counter_clockwise(self) -> LaserScan:
        """This scan with its beams in the order of increasing angle: a clockwise scan
        (negative ``angle_increment``) reversed, ``angle_min`` its last beam's angle and both
        increments negated, so that every beam keeps its direction, time and values; else
        itself."""
        n = len(self.ranges)
        if self.angle_increment >= 0 or n < 2:
            return self
        turned = np.arange(n - 1, -1, -1)
        return dataclasses.replace(
            self,
            stamp=self.stamp + self.time_increment * (n - 1),
            angle_min=self.angle_min + self.angle_increment * (n - 1),
            angle_increment=-self.angle_increment,
            time_increment=-self.time_increment,
            ranges=self.ranges[turned],
            intensities=self.intensities[turned]
            if len(self.intensities) == n
            else self.intensities,
        )

    @property
    def angles(self) -> NDArray[np.float64]:
        return self.angle_min + self.angle_increment * np.arange(len(self.ranges), dtype=np.float64)

    @property
    def beam_times(self) -> NDArray[np.float64]:
        return self.stamp + self.time_increment * np.arange(len(self.ranges), dtype=np.float64)

    @property
    def valid(self) -> NDArray[np.bool_]:
        """Beams with a usable return: finite and within [range_min, range_max)."""
        r = self.ranges
        with np.errstate(invalid="ignore"):
            return np.isfinite(r) & (r >= self.range_min) & (r < self.range_max)

    def points(self) -> NDArray[np.float64]:
        """(M, 2) xy of the valid returns in the scan frame."""
        ok = self.valid
        a = self.angles[ok]
        r = self.ranges[ok].astype(np.float64)
        return np.column_stack([r * np.cos(a), r * np.sin(a)])


@dataclass(frozen=True)
class PointSlice:
    """One ``sensor_msgs/PointCloud2`` message (a scanner slice/line) in its own frame.

    xyz: (N, 3) float64; intensity: (N,) float32 (zeros when the cloud has none);
    time: (N,) float64 absolute per-point time (the header stamp when the cloud has no time field);
    ring: (N,) int32 beam/ring index when the cloud has one, else the point's index.
    Non-finite points are dropped by the decoder.
    """

    stamp: float
    frame_id: str
    xyz: NDArray[np.float64]
    intensity: NDArray[np.float32]
    time: NDArray[np.float64]
    ring: NDArray[np.int32]

    def __len__(self) -> int:
        return len(self.xyz)


@dataclass(frozen=True)
class JointStateSample:
    """One ``sensor_msgs/JointState``: joint names with positions (rad or m) and velocities."""

    stamp: float
    names: tuple[str, ...]
    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]


@dataclass(frozen=True)
class TransformSample:
    """One transform of a ``tf2_msgs/TFMessage``: ``T_parent_child`` at ``stamp``."""

    stamp: float
    parent: str
    child: str
    translation: NDArray[np.float64]
    rotation_xyzw: NDArray[np.float64]
    static: bool


@dataclass(frozen=True)
class OdometrySample:
    """One ``nav_msgs/Odometry``: pose of ``child_frame`` in ``frame_id`` (6×6 covariance row-major)."""

    stamp: float
    frame_id: str
    child_frame: str
    translation: NDArray[np.float64]
    rotation_xyzw: NDArray[np.float64]
    covariance: NDArray[np.float64]


@dataclass(frozen=True)
class ImuSample:
    """One ``sensor_msgs/Imu``: orientation (xyzw), angular velocity (rad/s), linear acceleration (m/s²)."""

    stamp: float
    frame_id: str
    orientation_xyzw: NDArray[np.float64]
    angular_velocity: NDArray[np.float64]
    linear_acceleration: NDArray[np.float64]
