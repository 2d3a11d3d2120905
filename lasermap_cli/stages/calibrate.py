"""Pipeline stage: the scanner's extrinsics by entropy minimisation (``rig.yaml``)."""

from __future__ import annotations

from typing import Any

from lasermap_cli.commands.calibrate import run_stage
from lasermap_cli.config.calibrate import CalibrateConfig
from lasermap_cli.pipeline import StageContext


def run(ctx: StageContext) -> dict[str, Any]:
    assert isinstance(ctx.config, CalibrateConfig)
    return run_stage(
        ctx.log,
        ctx.path("trajectory_2d.tum"),
        ctx.path("rig.yaml"),
        ctx.config,
        rig=ctx.rig,
        scanner_topic=ctx.scanner_topic,
        progress=ctx.progress,
    )
