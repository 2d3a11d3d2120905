"""Robust weights for point pairs (M-estimators), so that people walking by don't pull surfaces apart."""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray

__all__ = ["RobustKernel", "robust_scale", "robust_weights"]

RobustKernel = Literal["none", "huber", "cauchy"]
F64 = NDArray[np.float64]


def robust_scale(residuals: F64, *, floor: float = 0.0) -> float:
    """σ ≈ 1.4826 · median |r| (the MAD of zero-mean residuals), at least ``floor``."""
    if len(residuals) == 0:
        return max(floor, 1e-9)
    return max(1.4826 * float(np.median(np.abs(residuals))), floor, 1e-9)


def robust_weights(residuals: F64, scale: float, kernel: RobustKernel, c: float) -> F64:
    """IRLS weights of ``residuals / scale`` for the kernel with tuning constant ``c``:
    Huber ``min(1, c/|x|)``, Cauchy ``1 / (1 + (x/c)²)``, none ``1``."""
    x = np.abs(residuals) / scale
    if kernel == "huber":
        return np.minimum(1.0, c / np.maximum(x, 1e-12))
    if kernel == "cauchy":
        return 1.0 / (1.0 + (x / c) ** 2)
    return np.ones_like(x)
