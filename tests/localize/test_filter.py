"""The filter's parts on their own (resampling, the models' optimum at the true pose) and over
the second walk: recovery after a kidnapping, motion from slam2d where there is no odometry."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.spatial.transform import Rotation

from lasermap_cli.localize import (
    MclParams,
    Observation,
    localization_map,
    localize,
    odometry_increment,
    pose_errors,
)
from lasermap_cli.localize.filter import low_variance_indices
from lasermap_cli.localize.models import loglik_2d, loglik_3d
from lasermap_cli.surfels import SurfelMap
from lasermap_cli.tools.localization import (
    PlanarTrack,
    observations_2d,
    observations_3d,
    slam2d_track,
    track_from_matrices,
)
from tests.localize.scenes import BASE_Z, SecondWalk, rms, start_pose

F64 = np.ndarray


def odometry_track(walk: SecondWalk) -> PlanarTrack:
    samples = walk.survey.odometry
    T = np.tile(np.eye(4), (len(samples), 1, 1))
    T[:, :3, :3] = Rotation.from_quat([s.rotation_xyzw for s in samples]).as_matrix()
    T[:, :3, 3] = [s.translation for s in samples]
    return track_from_matrices(np.array([s.stamp for s in samples]), T)


def profiler_observations(walk: SecondWalk, track: PlanarTrack) -> list[Observation]:
    T_base_profiler = walk.survey.gt_rig.sensor("profiler").T_base_sensor
    return list(observations_2d(walk.survey.profiler_scans, track, T_base_profiler, 0.2))


def test_low_variance_resampling_copies_in_proportion() -> None:
    rng = np.random.default_rng(0)
    weights = np.array([0.5, 0.25, 0.125, 0.125])
    picks = low_variance_indices(weights, 8, rng)
    np.testing.assert_array_equal(np.bincount(picks, minlength=4), [4, 2, 1, 1])


def test_odometry_increment_is_in_the_earlier_frame() -> None:
    a = np.array([1.0, 2.0, math.pi / 2])
    b = np.array([1.0, 3.0, math.pi])
    np.testing.assert_allclose(odometry_increment(a, b), [1.0, 0.0, math.pi / 2], atol=1e-12)


def test_both_models_peak_at_the_true_pose(map_surfels: SurfelMap, walk: SecondWalk) -> None:
    """Shifting or turning a true pose lowers both log-likelihoods (on average over the walk)."""
    track = odometry_track(walk)
    T_bs = walk.survey.gt_rig.sensor("scanner").T_base_sensor
    obs3 = list(observations_3d(walk.survey.scanner_slices, track, T_bs, 0.2))[::6]
    obs2 = profiler_observations(walk, track)[::6]
    map3 = localization_map(map_surfels, base_z=BASE_Z, profiler_z=0.08, model="3d")
    map2 = localization_map(map_surfels, base_z=BASE_Z, profiler_z=0.08, model="2d")
    offsets = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, math.radians(2.0)]])
    for obs, score in (
        (obs3, lambda P, o: loglik_3d(P, o.points, BASE_Z, map3.lookup, 0.04, 0.8, 0.2)),
        (obs2, lambda P, o: loglik_2d(P, o.points, map2.field, 0.05, 0.8, 0.2)),
    ):
        total = np.zeros(len(offsets))
        for o in obs:
            T = walk.survey.gt_trajectory.interpolate_matrices(np.array([o.time]))[0]
            truth = np.array([T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0])])
            total += score(truth + offsets, o)
        assert np.argmax(total) == 0, total


def _kidnapped(observations: list[Observation], at: int, jump: F64) -> list[Observation]:
    """The odometry after update ``at`` moved rigidly by ``jump`` (x, y, yaw): one increment
    the carrier never walked, the rest as measured."""
    c, s = math.cos(jump[2]), math.sin(jump[2])

    def moved(p: F64) -> F64:
        return np.array(
            [jump[0] + c * p[0] - s * p[1], jump[1] + s * p[0] + c * p[1], p[2] + jump[2]]
        )

    return observations[:at] + [
        dataclasses.replace(o, odometry=moved(o.odometry)) for o in observations[at:]
    ]


def test_recovery_after_a_kidnapping(map_surfels: SurfelMap, walk: SecondWalk) -> None:
    """Told it moved 2.9 m and turned 46° when it did not, the 2D filter loses the pose, its
    likelihood collapses, it re-seeds the floor and, for most random seeds, finds the pose
    again within the remaining 10 s; without recovery it never does."""
    observations = _kidnapped(
        profiler_observations(walk, odometry_track(walk)), 15, np.array([2.5, -1.5, 0.8])
    )
    lmap = localization_map(map_surfels, base_z=BASE_Z, profiler_z=0.08, model="2d")
    start = start_pose(walk.survey)
    found = 0
    for seed in range(6):
        result = localize(observations, lmap, MclParams(seed=seed), start=start)
        xy, _ = pose_errors(result, walk.survey.gt_trajectory)
        assert xy[:15].max() < 0.1 and xy[16:20].min() > 1.0  # tracked, then lost
        assert result.recoveries >= 1
        found += bool(xy[-10:].max() < 0.2)
    assert found >= 3, found  # measured: 4 of 6
    without = localize(
        observations, lmap, dataclasses.replace(MclParams(), recovery=False), start=start
    )
    assert pose_errors(without, walk.survey.gt_trajectory)[0][-10:].min() > 1.0


def test_motion_from_slam2d_without_odometry(map_surfels: SurfelMap, walk: SecondWalk) -> None:
    T_base_profiler = walk.survey.gt_rig.sensor("profiler").T_base_sensor
    track = slam2d_track(walk.survey.profiler_scans, T_base_profiler)
    observations = list(observations_2d(walk.survey.profiler_scans, track, T_base_profiler, 0.2))
    lmap = localization_map(map_surfels, base_z=BASE_Z, profiler_z=0.08, model="2d")
    result = localize(observations, lmap, MclParams(), start=start_pose(walk.survey))
    xy, _ = pose_errors(result, walk.survey.gt_trajectory)
    assert rms(xy) < 0.05, rms(xy)
