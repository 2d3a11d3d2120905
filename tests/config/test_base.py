from __future__ import annotations

from pathlib import Path

import pytest

from lasermap_cli.config.base import StageConfig, load_config
from lasermap_cli.errors import ConfigError


class Example(StageConfig):
    cell_size: float = 0.05
    iterations: int = 10


def test_yaml_overrides_only_what_it_names(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("# comment\niterations: 3\n")
    config = load_config(Example, path)
    assert config == Example(cell_size=0.05, iterations=3)
    assert load_config(Example, path, cell_size=0.1).cell_size == 0.1


def test_unknown_parameter_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("iterations: 3\n\ncel_size: 0.1\n")
    with pytest.raises(ConfigError, match=r"c\.yaml:3: unknown parameter 'cel_size'"):
        load_config(Example, path)


def test_bad_value_and_bad_yaml(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("iterations: many\n")
    with pytest.raises(ConfigError, match=r"c\.yaml:1: 'iterations'"):
        load_config(Example, path)
    path.write_text("iterations: [1\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(Example, path)
    with pytest.raises(ConfigError, match="not found"):
        load_config(Example, tmp_path / "none.yaml")


def test_a_bare_yaml_off_means_the_word(tmp_path: Path) -> None:
    """YAML 1.1 reads `off` as false; the switches whose values are words take it as 'off'."""
    from lasermap_cli.config.slam2d import Slam2dConfig

    path = tmp_path / "slam2d.yaml"
    path.write_text("correlative: off\nransac: off\n")
    config = load_config(Slam2dConfig, path)
    assert config.correlative == "off" and config.ransac == "off"
