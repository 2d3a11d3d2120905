"""A second walk (``scene_seed``): the same building in the first walk's world frame, another
start and direction on the route, and the first walk's outputs unchanged by the option."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lasermap_cli.cli import main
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


def _run(args: list[str]) -> int:
    with pytest.raises(SystemExit) as exc:
        main(args)
    return int(exc.value.code or 0)


def test_the_command_writes_a_second_walk_in_the_first_walks_frame(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    common = ["--preset", "tiny", "--duration", "2", "--people", "0", "--format", "mcap"]
    first, second = tmp_path / "first", tmp_path / "second"
    assert _run(["simulate", "-o", str(first), *common, "--seed", "1"]) == 0
    assert _run(["simulate", "-o", str(second), *common, "--scene-seed", "1", "--seed", "2"]) == 0
    # the building is written where the first walk's frame has it
    assert (first / "gt_scene.ply").read_bytes() == (second / "gt_scene.ply").read_bytes()
    one = json.loads((first / "survey.json").read_text())
    two = json.loads((second / "survey.json").read_text())
    assert "scene_seed" not in one["config"] and two["config"]["scene_seed"] == 1
    assert "first walk (seed 1" in two["frames"]["world"]
    capsys.readouterr()
    assert _run(["simulate", "-o", str(tmp_path / "bad"), *common, "--scene-route", "moon"]) == 3
    err = capsys.readouterr().err
    assert "scene_route" in err and len(err.strip().splitlines()) == 1, err
