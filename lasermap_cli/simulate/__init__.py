"""Simulated backpack surveys with ground truth, for tests, benchmarks and the sample data.

    survey = simulate_survey(preset_config("tiny", seed=1))
    write_survey(survey, "out", fmt="bag")   # out/survey.bag + gt_* files

A building floor (corridors, rooms, an atrium, pillars, furniture, walking people) is scanned
by a horizontal 2D profiler and a self-rotating 3D line scanner (or an actuated 2D lidar)
carried by a walking person; see `scene`, `motion`, `sensors` and `write`.
"""

from __future__ import annotations

from lasermap_cli.simulate.config import PRESETS, SurveyConfig, preset_config
from lasermap_cli.simulate.survey import SimulatedSurvey, simulate_survey
from lasermap_cli.simulate.write import LOG_FORMATS, write_survey

__all__ = [
    "LOG_FORMATS",
    "PRESETS",
    "SimulatedSurvey",
    "SurveyConfig",
    "preset_config",
    "simulate_survey",
    "write_survey",
]
