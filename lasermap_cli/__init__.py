"""lasermap: offline mobile laser mapping from ROS logs.

The API for scripts (loaded lazily, so ``import lasermap_cli`` stays light)::

    from lasermap_cli import open_log, run_survey, evaluate_survey

    summary = run_survey("survey.bag", "out/survey")           # the whole `lasermap run`
    figures = evaluate_survey("out/survey", "survey_ground_truth")

Every stage is also a plain function over arrays in its package (``slam2d``, ``unwind``,
``calibration``, ``semirigid``, ``maps``), with the reading and writing in ``io``.
"""

from __future__ import annotations

import importlib
import logging
from typing import Any

from lasermap_cli.errors import LasermapError

__version__ = "0.1.0"

_LAZY = {
    "Cloud": "lasermap_cli.cloud",
    "Rig": "lasermap_cli.io.rig",
    "Trajectory": "lasermap_cli.geometry.trajectory",
    "evaluate_survey": "lasermap_cli.evaluate",
    "load_pipeline": "lasermap_cli.pipeline",
    "open_log": "lasermap_cli.io.logs",
    "read_cloud": "lasermap_cli.io.clouds",
    "read_rig": "lasermap_cli.io.rig",
    "read_tum": "lasermap_cli.io.trajectories",
    "run_batch": "lasermap_cli.batch",
    "run_pipeline": "lasermap_cli.pipeline",
    "run_survey": "lasermap_cli.pipeline",
    "simulate_survey": "lasermap_cli.simulate",
    "write_cloud": "lasermap_cli.io.clouds",
    "write_report_html": "lasermap_cli.report_html",
}

__all__ = ["LasermapError", "__version__", *sorted(_LAZY)]

logging.getLogger(__name__).addHandler(logging.NullHandler())


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'lasermap_cli' has no attribute {name!r}")
