"""Planar (x, y, yaw) trajectories compared one pose to one pose: SE(2) alignment and errors."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["PlanarErrors", "align_se2", "planar_errors"]

F64 = NDArray[np.float64]


def align_se2(source: F64, target: F64) -> tuple[F64, F64]:
    """Rotation R (2 × 2) and translation t minimising Σ‖R·sᵢ + t − tᵢ‖² over (N, 2) positions:
    Umeyama 1991 (IEEE PAMI 13(4)), eqs. 34–42 without scale (evo's implementation)."""
    from evo.core.geometry import umeyama_alignment

    R, t, _ = umeyama_alignment(
        np.asarray(source, np.float64).T, np.asarray(target, np.float64).T, False
    )
    return np.asarray(R, np.float64), np.asarray(t, np.float64)


@dataclass(frozen=True)
class PlanarErrors:
    """Errors of an estimate against a reference after `align_se2` of the positions."""

    ate_rmse_m: float
    ate_max_m: float
    ate_median_m: float
    yaw_rmse_deg: float  # after removing the alignment's rotation
    poses: int

    def to_dict(self) -> dict[str, float | int]:
        return {
            "ate_rmse_m": round(self.ate_rmse_m, 4),
            "ate_max_m": round(self.ate_max_m, 4),
            "ate_median_m": round(self.ate_median_m, 4),
            "yaw_rmse_deg": round(self.yaw_rmse_deg, 3),
            "poses": self.poses,
        }


def planar_errors(estimate: F64, reference: F64) -> PlanarErrors:
    """ATE (RMSE, max, median of the position error, m) and yaw RMSE (deg) of (N, 3) x, y, yaw
    ``estimate`` against ``reference`` pose by pose, after the SE(2) Umeyama alignment."""
    est = np.asarray(estimate, np.float64)
    ref = np.asarray(reference, np.float64)
    if est.shape != ref.shape or est.ndim != 2 or est.shape[1] != 3 or len(est) < 2:
        raise ValueError(f"need two (N ≥ 2, 3) pose arrays, got {est.shape} and {ref.shape}")
    R, t = align_se2(est[:, :2], ref[:, :2])
    moved = est[:, :2] @ R.T + t
    d = np.hypot(*(moved - ref[:, :2]).T)
    dyaw = est[:, 2] + math.atan2(R[1, 0], R[0, 0]) - ref[:, 2]
    dyaw = np.mod(dyaw + math.pi, 2 * math.pi) - math.pi
    return PlanarErrors(
        ate_rmse_m=float(np.sqrt(np.mean(d * d))),
        ate_max_m=float(d.max()),
        ate_median_m=float(np.median(d)),
        yaw_rmse_deg=math.degrees(float(np.sqrt(np.mean(dyaw * dyaw)))),
        poses=len(est),
    )
