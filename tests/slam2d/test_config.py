"""configs/slam2d.yaml writes out exactly the model's defaults; the algorithm's defaults agree."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from lasermap_cli.config.base import load_config
from lasermap_cli.config.slam2d import Slam2dConfig
from lasermap_cli.errors import ConfigError
from lasermap_cli.slam2d.slam import Slam2dParams

YAML = Path(__file__).resolve().parents[2] / "configs" / "slam2d.yaml"


def test_yaml_names_every_default_with_the_same_value() -> None:
    data = yaml.safe_load(YAML.read_text())
    defaults = Slam2dConfig().model_dump()
    assert data == defaults
    assert load_config(Slam2dConfig, YAML) == Slam2dConfig()


def test_algorithm_defaults_match_the_config() -> None:
    cfg = Slam2dConfig().model_dump()
    params = dataclasses.asdict(Slam2dParams())
    assert {k: cfg[k] for k in params} == params


def test_unknown_key_is_a_config_error_with_the_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("cell_size: 0.05\ncell_sise: 0.1\n")
    with pytest.raises(ConfigError, match=r"bad.yaml:2: unknown parameter 'cell_sise'"):
        load_config(Slam2dConfig, path)
