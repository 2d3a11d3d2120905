"""A tiny simulated survey shared by the simulator tests (written once per module)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from lasermap_cli.simulate import SimulatedSurvey, preset_config, simulate_survey, write_survey
from tests.scene_mesh import mesh_distance as mesh_distance_to


@pytest.fixture(scope="package")
def tiny_survey() -> SimulatedSurvey:
    return simulate_survey(preset_config("tiny", seed=7, people=2))


@pytest.fixture(scope="package")
def tiny_dir(tiny_survey: SimulatedSurvey, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tiny")
    for fmt in ("bag", "ros2", "mcap"):
        write_survey(tiny_survey, out, fmt)
    return out


@pytest.fixture(scope="package")
def mesh_distance(
    tiny_survey: SimulatedSurvey,
) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    """Unsigned distance of world points to the static scene mesh (open3d)."""
    return mesh_distance_to(tiny_survey.scene)
