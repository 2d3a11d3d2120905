"""A tiny simulated survey shared by the simulator tests (written once per module)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from lasermap_cli.simulate import SimulatedSurvey, preset_config, simulate_survey, write_survey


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
    import open3d as o3d

    vertices, triangles = tiny_survey.scene.mesh()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(triangles.astype(np.uint32))
    )

    def distance(points: NDArray[np.float64]) -> NDArray[np.float64]:
        query = o3d.core.Tensor(np.asarray(points, dtype=np.float32))
        return scene.compute_distance(query).numpy().astype(np.float64)

    return distance
