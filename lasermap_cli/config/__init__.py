"""Configuration: one pydantic model per stage, YAML files that override only what they name."""

from __future__ import annotations

from lasermap_cli.config.base import StageConfig, load_config, load_yaml_with_lines, params_from

__all__ = ["StageConfig", "load_config", "load_yaml_with_lines", "params_from"]
