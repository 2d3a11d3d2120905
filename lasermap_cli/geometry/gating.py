"""Which sensor-frame returns a stage keeps: range limits and the carrier's blind sectors.

One definition for every stage that reads the 3D sensor (unwind, calibrate, refine), so the
clouds they write hold the same points. A minimum range also removes the carrier's own body
(self-returns) close to the sensor; blind sectors remove what the body hides at any range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Gating", "gate_mask"]


@dataclass(frozen=True)
class Gating:
    """min_range / max_range: metres from the sensor origin; blind_sectors_deg: azimuth
    intervals ``(start, end)`` in degrees, measured in the sensor frame's xy plane from +x
    towards +y (``start > end`` wraps through ±180°); points inside any interval are dropped."""

    min_range: float = 0.0
    max_range: float = math.inf
    blind_sectors_deg: tuple[tuple[float, float], ...] = ()


def gate_mask(
    xyz_sensor: NDArray[np.floating], gating: Gating
) -> tuple[NDArray[np.bool_], int, int]:
    """Keep-mask of sensor-frame points by range and blind sector; also the two drop counts
    (by range, and by sector among those the range kept)."""
    xyz_sensor = np.asarray(xyz_sensor)
    r2 = np.einsum("ij,ij->i", xyz_sensor, xyz_sensor)
    keep = np.ones(len(xyz_sensor), dtype=bool)
    if gating.min_range > 0.0:
        keep &= r2 >= gating.min_range**2
    if math.isfinite(gating.max_range):
        keep &= r2 <= gating.max_range**2
    dropped_range = len(keep) - int(np.count_nonzero(keep))
    dropped_blind = 0
    if gating.blind_sectors_deg:
        azimuth = np.degrees(np.arctan2(xyz_sensor[:, 1], xyz_sensor[:, 0]))
        blind = np.zeros(len(keep), dtype=bool)
        for start, end in gating.blind_sectors_deg:
            s = (start + 180.0) % 360.0 - 180.0
            e = (end + 180.0) % 360.0 - 180.0
            if s <= e:
                blind |= (azimuth >= s) & (azimuth <= e)
            else:
                blind |= (azimuth >= s) | (azimuth <= e)
        dropped_blind = int(np.count_nonzero(keep & blind))
        keep &= ~blind
    return keep, dropped_range, dropped_blind
