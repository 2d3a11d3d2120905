"""Pipeline stage: the navigation map of the final cloud (``occupancy.pgm/.yaml/.png``)."""

from __future__ import annotations

from typing import Any

from lasermap_cli.commands.export_map import run_export
from lasermap_cli.config.export import ExportConfig
from lasermap_cli.pipeline import StageContext


def run(ctx: StageContext) -> dict[str, Any]:
    assert isinstance(ctx.config, ExportConfig)
    config = ctx.config.model_copy(update={"occupancy": True})
    return run_export(ctx.out_dir, config=config, progress=ctx.progress, write_points=False)
