"""One synthetic room survey per test session (ray casting is the slow part: ≈2 s)."""

from __future__ import annotations

import pytest

from lasermap_cli.surfels import SurfelMap, build_surfel_map
from tests.surfels.synthetic import SyntheticSurvey, room_survey


@pytest.fixture(scope="session")
def room() -> SyntheticSurvey:
    return room_survey(40_000, seed=0)


@pytest.fixture(scope="session")
def room_surfels(room: SyntheticSurvey) -> SurfelMap:
    return build_surfel_map(room.points, room.origins)
