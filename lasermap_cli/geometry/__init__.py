"""SE(3) helpers on float64 arrays, the time-indexed `Trajectory`, and (`eigen3`) the closed-form
eigen-decomposition of many symmetric 3 × 3 matrices."""

from __future__ import annotations

from lasermap_cli.geometry.se3 import (
    compose,
    from_rotation_translation,
    invert,
    rotation_to_rpy_deg,
    rpy_deg_to_rotation,
    to_rotation_translation,
    transform_points,
)
from lasermap_cli.geometry.trajectory import Trajectory

__all__ = [
    "Trajectory",
    "compose",
    "from_rotation_translation",
    "invert",
    "rotation_to_rpy_deg",
    "rpy_deg_to_rotation",
    "to_rotation_translation",
    "transform_points",
]
