"""A tiny simulated survey with a depth camera (and wheel odometry), shared by the depth tests."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from lasermap_cli.simulate import SimulatedSurvey, preset_config, simulate_survey, write_survey
from tests.scene_mesh import mesh_distance as mesh_distance_to

#: a quarter-resolution Kinect v2 (same field of view) at 5 Hz: a few seconds to simulate
CAMERA = {"width": 128, "height": 106, "rate": 5.0}


@pytest.fixture(scope="package")
def depth_survey() -> SimulatedSurvey:
    return simulate_survey(
        preset_config(
            "tiny",
            seed=3,
            people=0,
            scanner_beams=8,
            scanner_slice_rate=10.0,
            odometry_rate=50.0,
            route="east",  # a corridor: walls within the camera's 4.5 m (after 9 s the walk
            duration=9.0,  # turns into open space a 70° camera sees nothing of)
            depth_camera=CAMERA,
        )
    )


@pytest.fixture(scope="package")
def depth_log(depth_survey: SimulatedSurvey, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_survey(depth_survey, tmp_path_factory.mktemp("depth"), "bag")


@pytest.fixture(scope="package")
def scene_distance(
    depth_survey: SimulatedSurvey,
) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    """Unsigned distance of world points to the static scene mesh (open3d)."""
    return mesh_distance_to(depth_survey.scene)
