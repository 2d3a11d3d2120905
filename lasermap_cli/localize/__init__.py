"""Monte Carlo localisation in a 3D surfel map (paper 004, §4): a particle filter over planar
poses with a 3D plane-to-plane model (scanner points against near-vertical surfels) or a 2D
model (profiler beams against the surfels at the scan height).

    lmap = localization_map(surfels, base_z=1.3, profiler_z=0.08, model="3d")
    result = localize(observations, lmap, MclParams(), start=(0.0, 0.0, 0.0))

`maps` precomputes the lookups, `models` scores measurements, `filter` holds the particles,
`run` ties them together over a stream of `Observation`s.
"""

from __future__ import annotations

from lasermap_cli.localize.filter import MclParams, MotionNoise, ParticleFilter
from lasermap_cli.localize.maps import MapParams
from lasermap_cli.localize.run import (
    LocalizationMap,
    LocalizationResult,
    Observation,
    localization_map,
    localize,
    odometry_increment,
    pose_errors,
)

__all__ = [
    "LocalizationMap",
    "LocalizationResult",
    "MapParams",
    "MclParams",
    "MotionNoise",
    "Observation",
    "ParticleFilter",
    "localization_map",
    "localize",
    "odometry_increment",
    "pose_errors",
]
