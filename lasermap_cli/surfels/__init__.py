"""3D surfel grid maps (paper 004, Kläß, Stückler & Behnke, §3): per voxel the points' normal
distribution, a normal facing the viewers, a planarity figure and the view directions.

- `accumulate`: per-voxel sums (count, Σq, Σqqᵀ, Σ view direction, view bits) built chunk by
  chunk (`SurfelAccumulator`); merging sums of disjoint chunks is exact, so memory grows with the
  voxels, not the points.
- `surfel_map`: `SurfelMap` from the sums (`surfels_from_sums`, `build_surfel_map`).
- `views`: the view-direction bins (a 32-bit mask of azimuth × elevation cells).

No file I/O here: `lasermap_cli.io.surfels` reads and writes the PLY, `lasermap_cli.tools.surfel_map`
builds a map from a survey's files.
"""

from __future__ import annotations

from lasermap_cli.surfels.accumulate import SurfelAccumulator, VoxelSums
from lasermap_cli.surfels.surfel_map import (
    SurfelMap,
    SurfelParams,
    build_surfel_map,
    surfels_from_sums,
)
from lasermap_cli.surfels.views import bin_directions, view_bits

__all__ = [
    "SurfelAccumulator",
    "SurfelMap",
    "SurfelParams",
    "VoxelSums",
    "bin_directions",
    "build_surfel_map",
    "surfels_from_sums",
    "view_bits",
]
