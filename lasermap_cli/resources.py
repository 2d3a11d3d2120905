"""The files lasermap ships beside its code: pipelines and commented configuration defaults.

They live in the repository's top-level ``pipelines/`` and ``configs/`` (the user-facing
copies, the one source of truth); ``lasermap_cli/data/`` links to them, so a wheel carries them
as package data and an installed lasermap finds them with `importlib.resources`.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

__all__ = ["configs_dir", "pipelines_dir"]


def _data(name: str) -> Path:
    return Path(str(files("lasermap_cli") / "data" / name))


def pipelines_dir() -> Path:
    """The shipped pipeline files (``backpack.yaml``, ``actuated_lidar.yaml``, …)."""
    return _data("pipelines")


def configs_dir() -> Path:
    """The shipped configuration files (every stage's defaults, commented; ``rigs/``)."""
    return _data("configs")
