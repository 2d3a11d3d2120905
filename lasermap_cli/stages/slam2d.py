"""Pipeline stage: planar trajectory and profiler map (``trajectory_2d.tum``, ``map_2d``)."""

from __future__ import annotations

from typing import Any

from lasermap_cli.commands.slam2d import run_stage
from lasermap_cli.config.slam2d import Slam2dConfig
from lasermap_cli.pipeline import StageContext


def run(ctx: StageContext) -> dict[str, Any]:
    assert isinstance(ctx.config, Slam2dConfig)
    return run_stage(
        ctx.log,
        ctx.out_dir,
        ctx.config,
        rig=ctx.rig,
        profiler_topic=ctx.profiler_topic,
        progress=ctx.progress,
    )
