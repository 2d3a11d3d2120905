"""Extrinsic self-calibration: Rényi quadratic entropy of the unwound cloud, minimised by Powell.

`entropy` holds the closest-point RQE (Sheehan et al. 2012; Elseberg et al. 2013),
`calibrate` the parameterised mount, the σ schedule and the weak-direction test.
"""

from __future__ import annotations

from lasermap_cli.calibration.calibrate import (
    MOUNT_PARAMETERS,
    CalibrationResult,
    MountProblem,
    StageRecord,
    apply_parameters,
    calibrate_mount,
    mount_entropy,
    scanner_problem,
)
from lasermap_cli.calibration.entropy import (
    neighbour_pairs,
    renyi_entropy,
    rqe_from_pairs,
    select_queries,
    voxel_time_subset,
)

__all__ = [
    "MOUNT_PARAMETERS",
    "CalibrationResult",
    "MountProblem",
    "StageRecord",
    "apply_parameters",
    "calibrate_mount",
    "mount_entropy",
    "neighbour_pairs",
    "renyi_entropy",
    "rqe_from_pairs",
    "scanner_problem",
    "select_queries",
    "voxel_time_subset",
]
