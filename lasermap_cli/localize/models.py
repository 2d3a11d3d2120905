"""Measurement models: the log-likelihood of one observation for every particle (paper 004,
§4.1, eq. 1: a mixture of a hit and a random-measurement term per measurement).

- `loglik_3d` (plane-to-plane): each scanner point (base frame) is placed by the particle's
  pose, its voxel's associated surfel looked up (`SurfelLookup`), and the point-to-plane
  residual r = n·(p − μ) scored by N(r; 0, σ² + nᵀΣn) — eq. 3 with the map surfel flattened
  along its normal (eq. 4) and the scan point as a degenerate surfel, so only the deviation
  along the map's normal counts. A point with no surfel near is explained by the random term.
- `loglik_2d` (the profiler's beams): each end point against the `DistanceField` at the scan
  height, N(d; 0, σ²) in the same mixture (a likelihood field over the surfels' trace: the
  line-to-plane model of eq. 6 with the line element shrunk to its end point).

Both sum log(α_hit·N + α_rand) over the measurements, so one outlier (a person, a door left
open) costs at most log(α_rand) instead of driving a particle's weight to zero.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from lasermap_cli.localize.maps import DistanceField, SurfelLookup

__all__ = ["loglik_2d", "loglik_3d"]

F64 = NDArray[np.float64]


def loglik_3d(
    particles: F64,
    points_base: F64,
    base_z: float,
    lookup: SurfelLookup,
    sigma: float,
    alpha_hit: float,
    alpha_rand: float,
) -> F64:
    """(P,) log-likelihood of the scanner points (M, 3) in base_link for particles (P, 3: x, y,
    yaw); base_link sits ``base_z`` above the map's origin, level. ``sigma`` in m."""
    return _loglik_3d(
        np.ascontiguousarray(particles, np.float64),
        np.ascontiguousarray(points_base, np.float64),
        float(base_z),
        lookup.origin,
        lookup.voxel_size,
        np.asarray(lookup.shape, np.int64),
        lookup.cells,
        lookup.mean,
        lookup.normal,
        1.0 / (2.0 * (sigma * sigma + lookup.normal_var)),
        np.sqrt(1.0 / (2.0 * math.pi * (sigma * sigma + lookup.normal_var))),
        alpha_hit,
        alpha_rand,
    )


@numba.njit(cache=True, fastmath=True)
def _loglik_3d(
    particles: F64,
    pts: F64,
    base_z: float,
    origin: F64,
    size: float,
    shape: NDArray[np.int64],
    cells: NDArray[np.int32],
    mean: F64,
    normal: F64,
    inv_two_var: F64,
    norm: F64,
    alpha_hit: float,
    alpha_rand: float,
) -> F64:
    nx, ny, nz = shape[0], shape[1], shape[2]
    inv = 1.0 / size
    log_rand = math.log(alpha_rand)
    out = np.empty(len(particles))
    for p in range(len(particles)):
        x, y, yaw = particles[p, 0], particles[p, 1], particles[p, 2]
        c, s = math.cos(yaw), math.sin(yaw)
        total = 0.0
        for m in range(len(pts)):
            qx = x + c * pts[m, 0] - s * pts[m, 1]
            qy = y + s * pts[m, 0] + c * pts[m, 1]
            qz = base_z + pts[m, 2]
            i = math.floor((qx - origin[0]) * inv)
            j = math.floor((qy - origin[1]) * inv)
            k = math.floor((qz - origin[2]) * inv)
            if i < 0 or j < 0 or k < 0 or i >= nx or j >= ny or k >= nz:
                total += log_rand
                continue
            sf = cells[(i * ny + j) * nz + k]
            if sf < 0:
                total += log_rand
                continue
            r = (
                normal[sf, 0] * (qx - mean[sf, 0])
                + normal[sf, 1] * (qy - mean[sf, 1])
                + normal[sf, 2] * (qz - mean[sf, 2])
            )
            total += math.log(
                alpha_hit * norm[sf] * math.exp(-r * r * inv_two_var[sf]) + alpha_rand
            )
        out[p] = total
    return out


def loglik_2d(
    particles: F64,
    endpoints_base: F64,
    field: DistanceField,
    sigma: float,
    alpha_hit: float,
    alpha_rand: float,
) -> F64:
    """(P,) log-likelihood of the profiler's beam end points (M, 2) in base_link (projected on
    its xy plane) for particles (P, 3: x, y, yaw); ``sigma`` in m."""
    return _loglik_2d(
        np.ascontiguousarray(particles, np.float64),
        np.ascontiguousarray(endpoints_base[:, :2], np.float64),
        field.origin,
        field.cell,
        field.distance,
        1.0 / (2.0 * sigma * sigma),
        1.0 / math.sqrt(2.0 * math.pi * sigma * sigma),
        float(field.distance.max()),
        alpha_hit,
        alpha_rand,
    )


@numba.njit(cache=True, fastmath=True)
def _loglik_2d(
    particles: F64,
    pts: F64,
    origin: F64,
    cell: float,
    distance: NDArray[np.float32],
    inv_two_var: float,
    norm: float,
    far: float,
    alpha_hit: float,
    alpha_rand: float,
) -> F64:
    nx, ny = distance.shape
    inv = 1.0 / cell
    out = np.empty(len(particles))
    for p in range(len(particles)):
        x, y, yaw = particles[p, 0], particles[p, 1], particles[p, 2]
        c, s = math.cos(yaw), math.sin(yaw)
        total = 0.0
        for m in range(len(pts)):
            qx = x + c * pts[m, 0] - s * pts[m, 1]
            qy = y + s * pts[m, 0] + c * pts[m, 1]
            i = math.floor((qx - origin[0]) * inv)
            j = math.floor((qy - origin[1]) * inv)
            d = far
            if i >= 0 and j >= 0 and i < nx and j < ny:
                d = distance[i, j]
            total += math.log(alpha_hit * norm * math.exp(-d * d * inv_two_var) + alpha_rand)
        out[p] = total
    return out
