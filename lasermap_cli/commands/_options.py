"""Options several commands share, declared once: the 3D sensor's gates."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import typer

if TYPE_CHECKING:
    from lasermap_cli.config.gating import GatingConfig

GATING_FILE = typer.Option(
    None,
    "--gating",
    exists=True,
    dir_okay=False,
    help="YAML overriding configs/gating.yaml (range gates, blind sectors); use the same one "
    "for unwind, calibrate and refine.",
)
MIN_RANGE = typer.Option(None, "--min-range", help="Override the gating's min_range, m.")
MAX_RANGE = typer.Option(None, "--max-range", help="Override the gating's max_range, m.")


def gating_config(
    path: Path | None, min_range: float | None, max_range: float | None
) -> GatingConfig:
    """The gates from ``--gating`` with the two range overrides."""
    from lasermap_cli.config.base import load_config
    from lasermap_cli.config.gating import GatingConfig

    return load_config(GatingConfig, path, min_range=min_range, max_range=max_range)
