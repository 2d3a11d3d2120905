"""One map walk and one second walk per session (ray casting is the slow part: ≈ 8 s)."""

from __future__ import annotations

from pathlib import Path

import pytest

from lasermap_cli.surfels import SurfelMap
from tests.localize.scenes import SecondWalk, map_walk, second_walk, write_map


@pytest.fixture(scope="session")
def map_surfels() -> SurfelMap:
    return map_walk()


@pytest.fixture(scope="session")
def map_file(map_surfels: SurfelMap, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_map(map_surfels, tmp_path_factory.mktemp("map"))


@pytest.fixture(scope="session")
def walk(tmp_path_factory: pytest.TempPathFactory) -> SecondWalk:
    return second_walk(tmp_path_factory.mktemp("walk2"), seed=2)
