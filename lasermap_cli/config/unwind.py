"""Parameters of the unwind stage (``lasermap unwind``); defaults in configs/unwind.yaml."""

from __future__ import annotations

from pydantic import Field, field_validator

from lasermap_cli.config.base import StageConfig

__all__ = ["UnwindConfig"]


class UnwindConfig(StageConfig):
    """Range gating, the carrier's blind sector, interpolation and streaming of the unwind."""

    min_range: float = Field(
        0.5, ge=0, description="drop returns nearer than this, m (the person carrying the rig)"
    )
    max_range: float = Field(80.0, gt=0, description="drop returns farther than this, m")
    blind_sectors_deg: list[tuple[float, float]] = Field(
        default_factory=list,
        description="azimuth intervals [start, end] in the sensor frame (from +x towards +y, "
        "deg; start > end wraps through ±180) whose returns are dropped (the carrier's body)",
    )
    pose_grid_dt: float = Field(
        0.002, gt=0, le=0.05, description="trajectory sampling step for the per-point poses, s"
    )
    batch_points: int = Field(
        1_000_000, ge=1000, description="points decoded, unwound and written per batch"
    )
    fields: list[str] = Field(
        default_factory=lambda: ["intensity", "time", "slice", "beam"],
        description="per-point attributes written besides xyz",
    )

    @field_validator("blind_sectors_deg")
    @classmethod
    def _sectors(cls, value: list[tuple[float, float]]) -> list[tuple[float, float]]:
        for start, end in value:
            if not (-360.0 <= start <= 360.0 and -360.0 <= end <= 360.0):
                raise ValueError(f"sector [{start}, {end}] is not within ±360 degrees")
        return value
