"""View-direction bins of a surfel: from which directions its voxel was seen, as a bitmask.

The unit sphere of directions *from the surface towards the sensor* is cut into
`AZIMUTH_BINS` × `ELEVATION_BINS` cells of equal solid angle: azimuth in equal sectors from +x
counter-clockwise, elevation in equal steps of sin(elevation) (bands [−1, −½), [−½, 0), [0, ½),
[½, 1]). Bit ``e · AZIMUTH_BINS + a`` of a uint32 is set when a ray came from cell (a, e). Paper
004 (Kläß et al., §3) keeps the view directions so that the navigation map can tell the side of
a wall that was seen from the side that never was (§5).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["AZIMUTH_BINS", "ELEVATION_BINS", "bin_directions", "view_bits"]

F64 = NDArray[np.float64]
AZIMUTH_BINS = 8
ELEVATION_BINS = 4  # 8 × 4 = 32 bits: one uint32 per surfel


def view_bits(directions: F64) -> NDArray[np.uint32]:
    """The one bit (uint32) of each direction (N, 3), any length (zero vectors give bit 0)."""
    d = np.asarray(directions, np.float64).reshape(-1, 3)
    norm = np.maximum(np.linalg.norm(d, axis=1), 1e-12)
    azimuth = np.arctan2(d[:, 1], d[:, 0]) % (2.0 * np.pi)
    a = np.minimum((azimuth * (AZIMUTH_BINS / (2.0 * np.pi))).astype(np.int64), AZIMUTH_BINS - 1)
    sin_el = d[:, 2] / norm
    e = np.clip(((sin_el + 1.0) * (ELEVATION_BINS / 2.0)).astype(np.int64), 0, ELEVATION_BINS - 1)
    return np.left_shift(np.uint32(1), (e * AZIMUTH_BINS + a).astype(np.uint32))


def bin_directions() -> F64:
    """(32, 3) unit direction at the centre of each bin, in bit order."""
    a = (np.arange(AZIMUTH_BINS) + 0.5) * (2.0 * np.pi / AZIMUTH_BINS)
    sin_el = (np.arange(ELEVATION_BINS) + 0.5) * (2.0 / ELEVATION_BINS) - 1.0
    cos_el = np.sqrt(1.0 - sin_el**2)
    out = np.empty((ELEVATION_BINS, AZIMUTH_BINS, 3))
    out[..., 0] = cos_el[:, None] * np.cos(a)[None, :]
    out[..., 1] = cos_el[:, None] * np.sin(a)[None, :]
    out[..., 2] = sin_el[:, None]
    return out.reshape(-1, 3)
