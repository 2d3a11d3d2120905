"""Pipeline stage: the cloud before calibration and refinement (``cloud_unwound.laz``)."""

from __future__ import annotations

from typing import Any

from lasermap_cli.commands.unwind import run_stage
from lasermap_cli.config.unwind import UnwindConfig
from lasermap_cli.pipeline import StageContext


def run(ctx: StageContext) -> dict[str, Any]:
    assert isinstance(ctx.config, UnwindConfig)
    return run_stage(
        ctx.log,
        ctx.path("trajectory_2d.tum"),
        ctx.path("cloud_unwound.laz"),
        ctx.config,
        rig=ctx.rig,
        scanner_topic=ctx.scanner_topic,
        progress=ctx.progress,
    )
