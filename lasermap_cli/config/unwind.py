"""Parameters of the unwind stage (``lasermap unwind``); defaults in configs/unwind.yaml."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from lasermap_cli.config.base import StageConfig

__all__ = ["UnwindConfig"]


class UnwindConfig(StageConfig):
    """Interpolation and streaming of the unwind (the gates are the pipeline's ``gating``)."""

    rig: Literal["prior", "calibrated"] = Field(
        "prior",
        description="the sensor's mount: prior (the rig file, else the log's tf) or calibrated "
        "(OUT/rig.yaml of a calibrate stage run before, in a pipeline)",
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

    def extra_inputs(self) -> tuple[str, ...]:
        return ("rig.yaml",) if self.rig == "calibrated" else ()
