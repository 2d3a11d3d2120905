"""A tiny simulated survey with a colour camera, its cloud in the map frame with each point's
true surface, and a run folder made of them (shared by the colour tests)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from lasermap_cli.cloud import Cloud
from lasermap_cli.io.clouds import write_cloud
from lasermap_cli.io.trajectories import write_tum
from lasermap_cli.simulate import SimulatedSurvey, preset_config, simulate_survey, write_survey

#: a 160×90 colour camera (1920×1080 scaled by 12) at 5 Hz: a few seconds to simulate
CAMERA = {"width": 160, "height": 90, "rate": 5.0}


@dataclass(frozen=True)
class TruthCloud:
    """Scanner points in the map frame (true poses), their times, and where each ray really
    met the scene: the noise-free point, its material and whether it was a person."""

    xyz: NDArray[np.float64]
    time: NDArray[np.float64]
    surface: NDArray[np.float64]
    material: NDArray[np.int64]
    dynamic: NDArray[np.bool_]


@pytest.fixture(scope="package")
def colour_survey() -> SimulatedSurvey:
    return simulate_survey(
        preset_config(
            "tiny",
            seed=5,
            people=1,
            scanner_beams=60,
            scanner_slice_rate=20.0,
            route="east",  # a corridor: walls near the camera all along
            duration=9.0,
            rgb_camera=CAMERA,
        )
    )


@pytest.fixture(scope="package")
def truth_cloud(colour_survey: SimulatedSurvey) -> TruthCloud:
    survey = colour_survey
    T_base_scanner = survey.gt_rig.sensor("scanner").T_base_sensor
    xyz, times, origins = [], [], []
    for s in survey.scanner_slices:
        T = survey.gt_trajectory.interpolate_matrices(s.time) @ T_base_scanner
        xyz.append(np.einsum("nij,nj->ni", T[:, :3, :3], s.xyz) + T[:, :3, 3])
        origins.append(T[:, :3, 3])
        times.append(s.time)
    points, o, t = np.concatenate(xyz), np.concatenate(origins), np.concatenate(times)
    d = points - o
    d /= np.linalg.norm(d, axis=1)[:, None]
    hits = survey.scene.cast(o, d, t, max_range=200.0)
    reach = np.where(np.isfinite(hits.range), hits.range, 0.0)
    return TruthCloud(points, t, o + d * reach[:, None], hits.material, hits.dynamic)


@pytest.fixture(scope="package")
def run_dir(
    colour_survey: SimulatedSurvey,
    truth_cloud: TruthCloud,
    tmp_path_factory: pytest.TempPathFactory,
) -> Path:
    """A finished run's folder (cloud.laz, trajectory.tum, report.json naming the log)."""
    root = tmp_path_factory.mktemp("colour")
    log = write_survey(colour_survey, root / "log", "bag")
    out = root / "run"
    out.mkdir()
    n = len(truth_cloud.xyz)
    cloud = Cloud(
        truth_cloud.xyz,
        truth_cloud.time,
        np.ones(n, np.float32),
        np.zeros(n, np.int64),
        np.zeros(n, np.int32),
    )
    write_cloud(out / "cloud.laz", cloud)
    write_tum(out / "trajectory.tum", colour_survey.gt_trajectory)
    (out / "report.json").write_text(json.dumps({"refine": {"log": str(log)}}))
    return out
