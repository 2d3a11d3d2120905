"""The range gates and blind sectors of the 3D sensor: one section shared by every stage that
reads it (unwind, calibrate, refine); defaults in configs/gating.yaml."""

from __future__ import annotations

from pydantic import Field, field_validator, model_validator

from lasermap_cli.config.base import StageConfig
from lasermap_cli.geometry.gating import Gating

__all__ = ["GatingConfig"]


class GatingConfig(StageConfig):
    """Which returns of the 3D sensor every stage keeps (the pipeline's ``gating`` section)."""

    min_range: float = Field(
        default=0.5,
        ge=0,
        description="drop returns nearer than this, m (the person carrying the rig)",
    )
    max_range: float = Field(default=80.0, gt=0, description="drop returns farther than this, m")
    blind_sectors_deg: list[tuple[float, float]] = Field(
        default_factory=list,
        description="azimuth intervals [start, end] in the sensor frame (from +x towards +y, "
        "deg; start > end wraps through ±180) whose returns are dropped (the carrier's body)",
    )

    @field_validator("blind_sectors_deg")
    @classmethod
    def _sectors(cls, value: list[tuple[float, float]]) -> list[tuple[float, float]]:
        for start, end in value:
            if not (-360.0 <= start <= 360.0 and -360.0 <= end <= 360.0):
                raise ValueError(f"sector [{start}, {end}] is not within ±360 degrees")
        return value

    @model_validator(mode="after")
    def _ordered(self) -> GatingConfig:
        if self.max_range <= self.min_range:
            raise ValueError(
                f"max_range ({self.max_range:g}) must exceed min_range ({self.min_range:g})"
            )
        return self

    def gating(self) -> Gating:
        """The gate as the algorithms take it."""
        return Gating(
            min_range=self.min_range,
            max_range=self.max_range,
            blind_sectors_deg=tuple((float(a), float(b)) for a, b in self.blind_sectors_deg),
        )
