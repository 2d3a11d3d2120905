"""A map walk and second walks of the simulated building, for the localisation tests and the
benchmark: the map is built from the first walk's scanner points placed by its ground truth
(a perfect survey), so the errors measured are the localiser's own."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.surfels import write_surfels
from lasermap_cli.simulate import SimulatedSurvey, preset_config, simulate_survey, write_survey
from lasermap_cli.surfels import SurfelMap, SurfelParams, build_surfel_map

__all__ = [
    "SecondWalk",
    "ground_truth_surfels",
    "map_walk",
    "planar_errors",
    "rms",
    "second_walk",
    "start_pose",
    "write_map",
]

F64 = NDArray[np.float64]
BASE_Z = 1.3  # the simulated base_link above the floor (the world frame's z = 0), m


def map_walk(
    preset: str = "tiny", *, seed: int = 1, beams: int = 300, rate: float = 100.0
) -> SurfelMap:
    """Surfels of a walk without people and with a denser scanner than the preset's (a 14 s
    tiny walk of 100 beams leaves most voxels with fewer than 4 points)."""
    survey = simulate_survey(
        preset_config(
            preset,
            seed=seed,
            people=0,
            scanner_beams=beams,
            scanner_slice_rate=rate,
            profiler_beams=3,  # the map is built from the scanner alone
        )
    )
    return ground_truth_surfels(survey)


def ground_truth_surfels(survey: SimulatedSurvey) -> SurfelMap:
    """The survey's scanner points in the world frame by the true trajectory and rig."""
    T_bs = survey.gt_rig.sensor("scanner").T_base_sensor
    xyz = np.concatenate([s.xyz for s in survey.scanner_slices])
    times = np.concatenate([s.time for s in survey.scanner_slices])
    T = survey.gt_trajectory.interpolate_matrices(times) @ T_bs
    points = np.einsum("nij,nj->ni", T[:, :3, :3], xyz) + T[:, :3, 3]
    return build_surfel_map(points, T[:, :3, 3], SurfelParams(voxel_size=0.1))


@dataclass(frozen=True)
class SecondWalk:
    """A second walk written as a log, with its ground truth in the map walk's world frame."""

    survey: SimulatedSurvey
    log: Path


def second_walk(
    out: Path, *, seed: int, scene_seed: int = 1, preset: str = "tiny", **overrides: object
) -> SecondWalk:
    """`lasermap simulate --scene-seed SCENE_SEED --seed SEED --odometry-rate 50` into ``out``."""
    options = {"odometry_rate": 50.0, **overrides}
    survey = simulate_survey(preset_config(preset, seed=seed, scene_seed=scene_seed, **options))
    return SecondWalk(survey, write_survey(survey, out, "bag"))


def start_pose(survey: SimulatedSurvey) -> tuple[float, float, float]:
    """base_link's true x, y, yaw (rad) at the start of the walk."""
    T = survey.gt_trajectory.interpolate_matrices(np.array([survey.gt_trajectory.start]))[0]
    return float(T[0, 3]), float(T[1, 3]), math.atan2(T[1, 0], T[0, 0])


def write_map(surfels: SurfelMap, folder: Path) -> Path:
    """surfels.ply in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    return write_surfels(folder / "surfels.ply", surfels)


def planar_errors(estimate: Trajectory, truth: Trajectory) -> tuple[F64, F64]:
    """Per estimated pose: xy distance (m) and absolute yaw difference (deg) from ``truth``."""
    T = truth.interpolate_matrices(estimate.times)
    E = estimate.matrices()
    xy = np.hypot(E[:, 0, 3] - T[:, 0, 3], E[:, 1, 3] - T[:, 1, 3])
    d = np.arctan2(E[:, 1, 0], E[:, 0, 0]) - np.arctan2(T[:, 1, 0], T[:, 0, 0])
    return xy, np.degrees(np.abs((d + np.pi) % (2.0 * np.pi) - np.pi))


def rms(values: F64) -> float:
    """Root mean square."""
    return float(np.sqrt(np.mean(np.square(values))))
