"""The profiler's roll, pitch and height against the 3D scanner's surfaces.

The profiler's returns must lie on the surfaces the scanner saw: with the trajectory and the
calibrated scanner, each return ``x = T_map_base(t) · T_base_profiler(θ) · p`` has a
point-to-plane residual ``n · (x − q)`` against the scanner cloud's local plane (normal ``n``,
centroid ``q`` of its nearest neighbours). Gauss–Newton over θ = (roll, pitch, z), small turns
about the base's x and y axes and a shift along its z, with Huber weights; x, y and yaw are the
planar SLAM's own and stay as they are.

Observability: a horizontal scan plane tilted by a small angle moves its returns up and down
along vertical walls, which does not change their distance to the wall, and a height change
does the same: against a building of vertical walls these parameters are invisible (and
harmless: the profiler's map and trajectory are planar). Sloped or horizontal surfaces at the
profiler's height (ramps, slanted walls, table tops, stairs) make them visible. The standard
error of each parameter, ``σ_r·sqrt((H⁻¹)_kk)`` from the Gauss–Newton matrix at the prior, says
which: a parameter whose error is above ``max_sigma_deg`` / ``max_sigma_z`` (the accuracy the
calibration must reach) is held at its prior and reported with that figure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from lasermap_cli.geometry.eigen3 import symmetric3_eigen
from lasermap_cli.geometry.trajectory import Trajectory

__all__ = ["PROFILER_PARAMETERS", "ProfilerFit", "ProfilerFitParams", "fit_profiler_mount"]

F64 = NDArray[np.float64]
#: the profiler's parameters this fit estimates (deltas: deg, deg, m, about/along base axes)
PROFILER_PARAMETERS = ("roll", "pitch", "z")


@dataclass(frozen=True)
class ProfilerFitParams:
    """neighbours / radius: the scanner points that make a return's local plane (within radius,
    m); max_flatness: a plane whose smallest eigenvalue exceeds this share of the sum is not one;
    max_distance: returns farther from their plane are left out (m); huber: the kernel's scale
    (m); iterations: Gauss–Newton steps; max_sigma_deg / max_sigma_z: the standard error above
    which a parameter counts as unobservable and is held; seed: the subsample of returns."""

    neighbours: int = 12
    radius: float = 0.15
    max_flatness: float = 0.05
    max_distance: float = 0.05
    huber: float = 0.01
    iterations: int = 6
    max_sigma_deg: float = 0.05
    max_sigma_z: float = 0.005
    seed: int = 0


@dataclass(frozen=True)
class ProfilerFit:
    """The fitted mount ``T_final`` (``T_init`` with the free deltas applied), the deltas and
    standard errors per parameter (deg, deg, m), the parameters held, and the residuals."""

    T_init: F64
    T_final: F64
    values: dict[str, float]
    sigma: dict[str, float]
    held: tuple[str, ...]
    pairs: int
    residual_rms: float

    def summary(self) -> dict[str, object]:
        return {
            "delta": {k: round(v, 6) for k, v in self.values.items()},
            "standard_error": {k: float(f"{v:.3g}") for k, v in self.sigma.items()},
            "held_at_prior": list(self.held),
            "pairs": self.pairs,
            "residual_rms_m": round(self.residual_rms, 5),
        }


def _apply(T_init: F64, delta: F64) -> F64:
    """``T_init`` with its rotation turned by (roll, pitch) rad about the base's x, y axes (the
    sensor turns about its own origin) and its origin raised by z (m)."""
    T = T_init.copy()
    T[:3, :3] = Rotation.from_rotvec([delta[0], delta[1], 0.0]).as_matrix() @ T_init[:3, :3]
    T[2, 3] += delta[2]
    return T


def _planes(
    tree: cKDTree, reference: F64, x: F64, params: ProfilerFitParams
) -> tuple[F64, F64, NDArray[np.bool_], F64]:
    """Normal and centroid of the scanner's local plane at each of ``x``, which have one, and
    the normal's angular uncertainty ``sqrt(λ₁ / (k·λ₂))`` (rad) from the fit's eigenvalues."""
    dist, idx = tree.query(x, k=params.neighbours, distance_upper_bound=params.radius)
    full = np.isfinite(dist).all(axis=1)
    idx = np.where(np.isfinite(dist), idx, 0)
    nb = reference[idx]  # (n, k, 3)
    centre = nb.mean(axis=1)
    d = nb - centre[:, None, :]
    cov = np.einsum("nki,nkj->nij", d, d) / params.neighbours
    values, normal = symmetric3_eigen(
        cov[:, 0, 0], cov[:, 1, 1], cov[:, 2, 2], cov[:, 0, 1], cov[:, 0, 2], cov[:, 1, 2]
    )
    flat = values[:, 0] <= params.max_flatness * np.maximum(values.sum(axis=1), 1e-12)
    spread = np.sqrt(
        np.maximum(values[:, 0], 0.0) / (params.neighbours * np.maximum(values[:, 1], 1e-12))
    )
    return normal, centre, full & flat, spread


def fit_profiler_mount(
    points: F64,
    times: F64,
    trajectory: Trajectory,
    T_base_profiler: F64,
    reference: F64,
    params: ProfilerFitParams = ProfilerFitParams(),
) -> ProfilerFit:
    """Fit the profiler's roll, pitch and height: ``points`` (N, 3) its returns in its own
    frame at ``times`` (N,), ``trajectory`` of the base, ``reference`` (M, 3) the scanner's
    cloud in the map frame (module docstring)."""
    T_init = np.asarray(T_base_profiler, dtype=np.float64)
    inside = (times >= trajectory.start) & (times <= trajectory.end)
    points, times = np.asarray(points, np.float64)[inside], np.asarray(times, np.float64)[inside]
    names = PROFILER_PARAMETERS
    if len(points) < 10 or len(reference) < params.neighbours:
        nan = dict.fromkeys(names, math.inf)
        return ProfilerFit(T_init, T_init, dict.fromkeys(names, 0.0), nan, names, 0, math.nan)
    R_mb, t_mb = trajectory.interpolate(times)
    R_mb_m = R_mb.as_matrix()
    tree = cKDTree(reference)
    delta = np.zeros(3)
    free = np.ones(3, dtype=bool)
    sigma = np.full(3, math.inf)
    pairs, rms = 0, math.nan
    for iteration in range(params.iterations):
        T = _apply(T_init, delta)
        turned = points @ T[:3, :3].T  # returns in base axes, from the sensor's origin
        q_b = turned + T[:3, 3]
        x = np.einsum("nij,nj->ni", R_mb_m, q_b) + t_mb
        normal, centre, ok, spread = _planes(tree, reference, x, params)
        r = np.einsum("ni,ni->n", normal, x - centre)
        ok &= np.abs(r) < params.max_distance
        n, r, q, R = normal[ok], r[ok], turned[ok], R_mb_m[ok]
        # a plane tells height and tilt through its normal's vertical part only where that part
        # is above its own noise: vertical walls' noisy normals would see what is not there
        sloped = np.abs(n[:, 2]) > 3.0 * spread[ok]
        pairs = int(ok.sum())
        if pairs < 10:
            break
        # d x / d(roll, pitch) = R_mb · (e_k × R_bp·p); d x / d z = R_mb · e_z
        n_b = np.einsum("nji,nj->ni", R, np.where(sloped[:, None], n, n * [1.0, 1.0, 0.0]))
        # (the normal in the base frame, its vertical part kept where it is significant)
        J = np.column_stack(
            [
                np.einsum("ni,ni->n", n_b, np.cross([1.0, 0.0, 0.0], q)),
                np.einsum("ni,ni->n", n_b, np.cross([0.0, 1.0, 0.0], q)),
                n_b[:, 2],
            ]
        )
        w = np.minimum(1.0, params.huber / np.maximum(np.abs(r), 1e-12))
        H = (J * w[:, None]).T @ J
        g = (J * w[:, None]).T @ r
        rms = float(np.sqrt(np.average(r * r, weights=w)))
        if iteration == 0:  # observability at the prior
            cov = np.linalg.pinv(H) * rms**2
            sigma = np.sqrt(np.maximum(np.diag(cov), 0.0))
            limits = np.array([math.radians(params.max_sigma_deg)] * 2 + [params.max_sigma_z])
            free = sigma <= limits
            if not free.any():
                break
        Hf = H[np.ix_(free, free)]
        step = -np.linalg.solve(Hf, g[free])
        delta[free] += step
        if np.all(np.abs(step) < np.array([1e-6, 1e-6, 1e-5])[free]):
            break
    units = np.array([math.degrees(1.0), math.degrees(1.0), 1.0])
    values = {k: float(v) for k, v in zip(names, delta * units, strict=True)}
    sig = {k: float(v) for k, v in zip(names, sigma * units, strict=True)}
    held = tuple(k for k, f in zip(names, free, strict=True) if not f)
    return ProfilerFit(T_init, _apply(T_init, delta), values, sig, held, pairs, rms)
