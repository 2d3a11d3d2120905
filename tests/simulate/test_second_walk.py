"""A second walk (``scene_seed``): the same building in the first walk's world frame, another
start and direction on the route, and the first walk's outputs unchanged by the option."""

from __future__ import annotations

import numpy as np

from lasermap_cli.simulate import preset_config, simulate_survey


def test_second_walk_shares_the_first_walks_world_frame() -> None:
    first = simulate_survey(preset_config("tiny", seed=1, duration=3.0, people=0))
    again = simulate_survey(preset_config("tiny", seed=1, duration=3.0, people=0, scene_seed=1))
    second = simulate_survey(preset_config("tiny", seed=2, duration=3.0, people=0, scene_seed=1))
    a, _ = first.scene.mesh(cylinder_segments=8)
    b, _ = second.scene.mesh(cylinder_segments=8)
    np.testing.assert_array_equal(a, b)  # the building sits where the first walk's map has it
    assert first.summary["world_from_building"] == second.summary["world_from_building"]
    np.testing.assert_allclose(first.gt_trajectory.translations[0, :2], 0.0, atol=1e-9)
    # its own start: elsewhere on the route, drawn from its seed
    walk = second.summary["walk"]
    assert 0.0 <= float(walk["start_fraction"]) < 1.0 and walk["reverse"] in (0, 1)
    assert np.linalg.norm(second.gt_trajectory.translations[0, :2]) > 0.5
    # a second walk of the first walk's own seed walks the same route from elsewhere
    assert again.summary["walk"]["route"] == first.summary["walk"]["route"]


def test_a_first_walk_is_unchanged_by_the_option() -> None:
    plain = simulate_survey(preset_config("tiny", seed=3, duration=3.0))
    assert "start_fraction" not in plain.summary["walk"]
    assert plain.config.scene_seed is None
    dumped = plain.config.model_dump()
    assert dumped["scene_seed"] is None and dumped["scene_route"] is None
