"""Parameters of the calibrate stage (``lasermap calibrate``); defaults in configs/calibrate.yaml."""

from __future__ import annotations

from pydantic import Field, field_validator

from lasermap_cli.config.base import StageConfig

__all__ = ["CALIBRATION_PARAMETERS", "CalibrateConfig"]

CALIBRATION_PARAMETERS = ("x", "y", "z", "roll", "pitch", "yaw", "time_offset", "lean")


class CalibrateConfig(StageConfig):
    """Rényi-quadratic-entropy calibration of the 3D sensor's mount (Powell, coarse to fine)."""

    parameters: list[str] = Field(
        default_factory=lambda: ["x", "y", "z", "roll", "pitch", "yaw"],
        description="parameters to estimate: the mount's x y z roll pitch yaw, the sensor's "
        "time_offset, the carrier's lean while walking (weakly observable ones are held)",
    )
    sigmas: list[float] = Field(
        default_factory=lambda: [0.2, 0.08, 0.03, 0.015],
        description="kernel σ schedule, coarse to fine, m",
    )
    translation_sigma_max: float = Field(
        0.05, gt=0, description="translations are optimised only at σ ≤ this, m"
    )
    radius_factor: float = Field(3.0, gt=0, description="pair search radius in σ")
    min_dt: float = Field(
        1.0, gt=0, description="least time between the two points of a pair, s (≈ one sweep)"
    )
    query_voxel: float = Field(0.05, gt=0, description="one query point per voxel of this size, m")
    max_queries: int = Field(10000, ge=100, description="query points (fixed for the run)")
    max_neighbours: int = Field(32, ge=1, description="pairs kept per query (random, weighted)")
    reference_voxel_factor: float = Field(
        1.0, gt=0, description="reference set: one point per (factor·σ voxel, min_dt block)"
    )
    xtol: float = Field(0.02, gt=0, description="Powell xtol in steps (1 = 1 cm / 0.5° / 2 ms)")
    ftol: float = Field(1e-6, gt=0, description="Powell relative ftol on the entropy")
    max_rounds: int = Field(4, ge=1, description="pair searches per σ at most")
    move_tolerance: float = Field(
        0.2, gt=0, description="repeat a σ while a round moves points by more than this·σ"
    )
    max_evaluations: int = Field(3000, ge=10, description="entropy evaluations in all")
    max_translation: float = Field(0.25, gt=0, description="largest correction of the prior, m")
    max_rotation_deg: float = Field(10.0, gt=0, description="largest correction, deg")
    max_time_offset: float = Field(0.05, gt=0, description="largest time offset correction, s")
    weak_ratio: float = Field(
        0.05,
        ge=0,
        lt=1,
        description="hold parameters whose entropy curvature is below this × "
        "the strongest of their kind",
    )
    hold_weak: bool = Field(True, description="hold weakly observable parameters at the prior")
    pool_points: int = Field(
        1_500_000, ge=1000, description="scanner points (random subset) the calibration uses"
    )
    seed: int = Field(0, description="seed of the random choices (pool, queries, pairs)")
    profiler: bool = Field(
        False,
        description="also fit the profiler's roll, pitch and height against the scanner's "
        "surfaces (held where the survey cannot show them, e.g. only vertical walls); "
        "experimental: needs a 6-DoF trajectory (OUT/trajectory.tum) and sloped surfaces",
    )
    profiler_scans: int = Field(400, ge=10, description="profiler scans the fit uses (evenly)")

    @field_validator("parameters")
    @classmethod
    def _known(cls, value: list[str]) -> list[str]:
        unknown = [p for p in value if p not in CALIBRATION_PARAMETERS]
        if unknown:
            raise ValueError(
                f"unknown parameter(s) {', '.join(unknown)} "
                f"(known: {', '.join(CALIBRATION_PARAMETERS)})"
            )
        if not value:
            raise ValueError("at least one parameter")
        return value

    @field_validator("sigmas")
    @classmethod
    def _schedule(cls, value: list[float]) -> list[float]:
        if not value or any(s <= 0 for s in value):
            raise ValueError("a non-empty list of positive σ values")
        return value
