"""Pipeline stage: semi-rigid refinement (``trajectory.tum``, ``cloud.laz``)."""

from __future__ import annotations

from typing import Any

from lasermap_cli.commands.refine import run_stage
from lasermap_cli.config.refine import RefineConfig
from lasermap_cli.pipeline import StageContext


def run(ctx: StageContext) -> dict[str, Any]:
    assert isinstance(ctx.config, RefineConfig)
    calibrated = ctx.path("rig.yaml")
    return run_stage(
        ctx.log,
        ctx.out_dir,
        ctx.config,
        trajectory=ctx.path("trajectory_2d.tum"),
        rig=calibrated if calibrated.is_file() else ctx.rig,
        scanner_topic=ctx.scanner_topic,
        progress=ctx.progress,
    )
