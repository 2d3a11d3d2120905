"""Semi-rigid SLAM (Elseberg, Borrmann, Nüchter 2012/2013): a 6-DoF pose per scanner slice,
optimised until the cloud agrees with itself.

`refine_trajectory` is the entry point (arrays and a `RefineParams` in, refined slice poses and
per-iteration figures out; the refine stage in `lasermap_cli.stages.refine` does the I/O);
`semirigid.Refinement` owns the problem's state. The steps live in small modules: `pairs`
(closest points far apart in time over a compiled hash grid, normals), `coarse` (the optional coarse step: sections
registered pairwise, revisits, a pose graph in x, y and heading), `consistent` (LUM over
sections), `linear`
(block-sparse system and factorisation), `banded` (the compiled banded Cholesky and PCG), `terms` (chain, position prior, floor, gauge), `robust`
(M-estimator weights), `ground` (floor plane), `poses` (interpolation and twist updates),
`sections` (subsampling, section representatives), `params` (the parameters).
"""

from __future__ import annotations

from lasermap_cli.semirigid.params import RefineParams
from lasermap_cli.semirigid.semirigid import IterationStats, RefineResult, refine_trajectory

__all__ = ["IterationStats", "RefineParams", "RefineResult", "refine_trajectory"]
