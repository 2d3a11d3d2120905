"""Extrinsic self-calibration by minimising the cloud's Rényi quadratic entropy with Powell.

The unwound cloud is sharpest at the true extrinsics (Sheehan, Harrison & Newman, IJRR 2012;
Elseberg, Borrmann & Nüchter, Remote Sensing 2013): we minimise the closest-point RQE of
`lasermap_cli.calibration.entropy` over the parameters of one mount with Powell's derivative-free
method (`scipy.optimize.minimize(method="Powell")`).

Every point of the pool reaches the map through a chain whose only unknown is the mount
``T(θ)`` (e.g. ``T_base_scanner``):

    x_i = M_i · T(θ) · p_i + c_i,        (M_i, c_i) = rotation and translation after the mount

(the rotating scanner: ``M_i, c_i = T_map_base(t_i + δ)``; the actuated lidar:
``T_map_base(t_i) · T_base_tiltbase · Rot_axis(angle(t_i))``). ``θ`` perturbs the prior:
translation ``t = t₀ + (x, y, z)`` and rotation ``R = exp([roll, pitch, yaw]ₓ) · R₀`` (small
rotations about the outer frame's axes), plus optionally the time offset ``δ``.

Speed (one evaluation ≈ 4 ms for 10⁴ queries × ≤ 32 pairs): per schedule stage the
closest-point pairs are searched once (KD-tree) at the stage's start; during Powell only the
~10⁵ points those pairs touch are transformed and the kernel is summed over the fixed, weighted
pairs, which also makes the objective smooth (no pairs popping in and out at the radius). As
with fixed correspondences in ICP, a fixed pair set pulls towards where it was drawn, so a stage
is repeated with fresh pairs until a round moves the points by less than 0.2 σ. The schedule
runs coarse to fine in σ (20 cm → 1.5 cm) so that it converges from a few degrees off; Powell's
first steps are small (1 cm, 0.5°: the ``direc`` matrix, in scaled units) and bounded.

Weak directions: parameters the entropy cannot see (a shift that moves the whole cloud, e.g.
the height of a scanner on a rig that only yaws) leave the objective flat; Powell would wander
along them. When a parameter joins the optimisation (rotations, the lean and the time offset
at the first, coarsest σ; translations once σ ≤ 5 cm, after the rotation is fixed: a few cm of
shift are invisible through a 20 cm kernel), the curvature of H along it (central differences of
one Powell step) is compared with the largest curvature of its kind (translations with
translations, rotations and the lean with rotations); parameters below ``weak_ratio`` of it are
held at their prior and reported as unobservable. (Measured: on the simulated backpack walk the
scanner's height has ~0.2 % of the curvature of x and y, i.e. the entropy cannot see it.)

The time offset turns the cloud by the carrier's turn rate × δ, an error that grows with range
as a rotation's does, so it joins with the rotations: joined later, the mount's yaw had already
taken up the turns' smear at the coarse σ (measured on three 30 s walks with 8–30 ms offsets and
the true trajectory: errors of 0.8–16 ms and up to 1.1° of yaw; joining with the rotations,
≤ 0.2 ms and ≤ 0.08°).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from lasermap_cli.calibration.entropy import (
    kernel_sum_sq,
    neighbour_pairs,
    rqe,
    rqe_from_pairs,
    select_queries,
    voxel_time_subset,
)
from lasermap_cli.errors import StageError
from lasermap_cli.geometry.se3 import rotation_to_rpy_deg
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.semirigid.gait import gait_strength
from lasermap_cli.unwind import PoseGrid

__all__ = [
    "MOUNT_PARAMETERS",
    "CalibrationParams",
    "CalibrationResult",
    "MountProblem",
    "StageRecord",
    "apply_parameters",
    "calibrate_mount",
    "map_points",
    "mount_entropy",
    "scanner_problem",
]

logger = logging.getLogger(__name__)

F64 = NDArray[np.float64]
IntArray = NDArray[np.int64]
#: (indices into the pool, time shift δ) → (M (9, n), c (3, n)), the chain after the mount,
#: component-major (row-major 3×3 rotation, translation)
OuterChain = Callable[[IntArray, float], tuple[F64, F64]]

#: parameter name → (kind, Powell step in its unit); units: m, degrees, seconds
MOUNT_PARAMETERS: dict[str, tuple[str, float]] = {
    "x": ("translation", 0.01),
    "y": ("translation", 0.01),
    "z": ("translation", 0.01),
    "roll": ("rotation", 0.5),
    "pitch": ("rotation", 0.5),
    "yaw": ("rotation", 0.5),
    "time_offset": ("time", 0.002),
    "lean": ("rotation", 0.5),
}
_ORDER = tuple(MOUNT_PARAMETERS)


@dataclass(frozen=True)
class MountProblem:
    """The pool of points that the calibration sees.

    points: (N, 3) float64 in the mount's child frame (e.g. the scanner frame);
    times: (N,) float64 absolute; T_init: 4×4 prior of the mount; outer: the fixed chain after
    the mount, ``outer(indices, δ) -> (M (9, n), c (3, n))`` component-major (see the module
    docstring; `scanner_problem` builds it from a trajectory). ``time_bounds`` is the span where
    ``outer`` is valid. For an actuated lidar pass points already turned by the joint angle into
    the actuator base (``Rot_axis(angle(t))·T_axis_laser·p``) and ``T_init = T_base_tiltbase``.
    ``gait`` (N,): the carrier's gait strength at each point's time (0 standing, ≈1 cruising),
    which the ``lean`` parameter scales: a walker pitches forward by ``lean·gait`` about the
    base's y axis (None: no lean is modelled). The optimisation turns the base by
    ``lean·(gait − mean gait)``, so that the mount's pitch and the lean are nearly uncorrelated
    (a lean at the mean gait is a mount pitch); `CalibrationResult.T_final` takes the mean part
    out of the mount again.
    """

    points: F64
    times: F64
    T_init: F64
    outer: OuterChain
    time_bounds: tuple[float, float] = (-math.inf, math.inf)
    gait: F64 | None = None

    @cached_property
    def mean_gait(self) -> float:
        return float(np.mean(self.gait)) if self.gait is not None and len(self.gait) else 0.0


@dataclass(frozen=True)
class StageRecord:
    """One σ of the schedule: entropy per Powell iteration (first = at the stage's start)."""

    sigma: float
    radius: float
    rounds: int
    pairs: int
    points_touched: int
    evaluations: int
    entropy: list[float]
    wall_s: float
    values: dict[str, float]


@dataclass(frozen=True)
class CalibrationResult:
    """Outcome of `calibrate_mount`: the calibrated mount and how it was reached.

    ``values_*``: parameter deltas from the prior (m, deg, s); ``held``: parameters kept at
    their prior (too weakly observable); ``curvature``: d²H/dθ² per asked parameter (per unit²:
    m, deg, s) where it joined the optimisation (rotations at the prior with the coarsest σ,
    translations at the first σ ≤ ``translation_sigma_max``), used for the weak-direction test.
    """

    T_init: F64
    T_final: F64
    time_offset: float
    parameters: tuple[str, ...]
    free: tuple[str, ...]
    held: tuple[str, ...]
    values_final: dict[str, float]
    curvature: dict[str, float]
    stages: list[StageRecord]
    evaluations: int
    wall_s: float
    queries: int
    pool_points: int
    notes: list[str] = field(default_factory=list)

    @property
    def lean_deg(self) -> float:
        """The carrier's forward lean at full gait, deg (0 when not estimated)."""
        return float(self.values_final.get("lean", 0.0))

    @property
    def entropy_history(self) -> list[float]:
        return [h for s in self.stages for h in s.entropy]

    def summary(self) -> dict[str, object]:
        """JSON-friendly figures for report.json."""

        def mount(T: F64) -> dict[str, list[float]]:
            rpy = rotation_to_rpy_deg(Rotation.from_matrix(T[:3, :3]))
            return {
                "translation": [round(float(v), 6) for v in T[:3, 3]],
                "rotation_rpy_deg": [round(float(v), 5) for v in rpy],
            }

        return {
            "initial": {**mount(self.T_init), "time_offset": 0.0},
            "final": {
                **mount(self.T_final),
                "time_offset": round(self.time_offset, 6),
                **({"carrier_lean_deg": round(self.lean_deg, 4)} if "lean" in self.free else {}),
            },
            "delta": {k: round(v, 6) for k, v in self.values_final.items()},
            "parameters": list(self.parameters),
            "optimised": list(self.free),
            "held_at_prior": list(self.held),
            "curvature_at_entry": {k: float(f"{v:.4g}") for k, v in self.curvature.items()},
            "evaluations": self.evaluations,
            "wall_s": round(self.wall_s, 3),
            "queries": self.queries,
            "pool_points": self.pool_points,
            "stages": [
                {
                    "sigma": s.sigma,
                    "radius": s.radius,
                    "rounds": s.rounds,
                    "pairs": s.pairs,
                    "points_touched": s.points_touched,
                    "evaluations": s.evaluations,
                    "wall_s": round(s.wall_s, 3),
                    "entropy": [round(h, 6) for h in s.entropy],
                }
                for s in self.stages
            ],
            "notes": list(self.notes),
        }


def apply_parameters(T_init: F64, values: dict[str, float]) -> tuple[F64, float]:
    """Mount ``T(θ)`` and time offset δ for parameter deltas ``values`` (m, deg, s)."""
    T = np.array(T_init, dtype=np.float64, copy=True)
    rotvec = np.radians([values.get("roll", 0.0), values.get("pitch", 0.0), values.get("yaw", 0.0)])
    if np.any(rotvec):
        T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix() @ T[:3, :3]
    T[:3, 3] += [values.get("x", 0.0), values.get("y", 0.0), values.get("z", 0.0)]
    return T, float(values.get("time_offset", 0.0))


@njit(cache=True, parallel=True)
def _rotate(R: F64, t: F64, p: F64) -> F64:
    """(3, n) component-major ``R·p + t`` for (3, n) points, compiled, points in parallel
    (the sums in numpy's order, so the values are numpy's; BLAS is slow for k = 3)."""
    out = np.empty_like(p)
    for i in prange(p.shape[1]):
        for r in range(3):
            out[r, i] = R[r, 0] * p[0, i] + R[r, 1] * p[1, i] + R[r, 2] * p[2, i] + t[r]
    return out


@njit(cache=True, parallel=True)
def _outer_apply(M: F64, c: F64, q: F64) -> F64:
    """(3, n) ``M_i·q_i + c_i`` with M (9, n) and c, q (3, n) component-major."""
    out = np.empty_like(q)
    for i in prange(q.shape[1]):
        for r in range(3):
            out[r, i] = (
                M[3 * r, i] * q[0, i] + M[3 * r + 1, i] * q[1, i] + M[3 * r + 2, i] * q[2, i]
            ) + c[r, i]
    return out


@njit(cache=True, parallel=True)
def _pair_d2(x: F64, a: IntArray, b: IntArray) -> F64:
    """Squared distances between the (3, n) points ``x`` of each pair ``(a, b)``: one pass
    instead of six gathers (numpy's order of the sums, so its values)."""
    d2 = np.empty(len(a))
    for k in prange(len(a)):
        i, j = a[k], b[k]
        s = 0.0
        for r in range(3):
            d = x[r, i] - x[r, j]
            s += d * d
        d2[k] = s
    return d2


def _chain_arrays(problem: MountProblem, idx: IntArray, shift: float) -> tuple[F64, F64]:
    M, c = problem.outer(idx, shift)
    return M, c


def _lean(gait: F64 | None, lean_deg: float, q: F64) -> F64:
    """(3, n) base-frame points ``q`` pitched forward by ``lean·gait`` (the carrier's lean;
    ``gait`` centred on the pool's mean, see `MountProblem`), in place."""
    if not lean_deg or gait is None:
        return q
    a = math.radians(lean_deg) * gait
    c, s = np.cos(a), np.sin(a)
    x = c * q[0] + s * q[2]
    q[2] = c * q[2] - s * q[0]
    q[0] = x
    return q


def _centred_gait(problem: MountProblem, idx: IntArray) -> F64 | None:
    return None if problem.gait is None else problem.gait[idx] - problem.mean_gait


class _Objective:
    """RQE over fixed weighted pairs as a function of the free parameters (Powell units)."""

    def __init__(
        self,
        problem: MountProblem,
        first: IntArray,
        second: IntArray,
        weights: F64,
        sigma: float,
        n_terms: int,
        base: dict[str, float],
        free: Sequence[str],
    ) -> None:
        touched, inverse = np.unique(np.concatenate([first, second]), return_inverse=True)
        self.problem = problem
        self.touched = touched
        self.a = inverse[: len(first)].astype(np.int64)
        self.b = inverse[len(first) :].astype(np.int64)
        self.weights = np.asarray(weights, dtype=np.float64)
        self.sigma = sigma
        self.n_terms = n_terms
        self.base = dict(base)
        self.free = tuple(free)
        self.scales = np.array([MOUNT_PARAMETERS[p][1] for p in self.free])
        self.p = np.ascontiguousarray(problem.points[touched].T)
        self.shift_is_free = "time_offset" in self.free
        self._outer = _chain_arrays(problem, touched, self.base.get("time_offset", 0.0))
        self._gait = _centred_gait(problem, touched)
        self.evaluations = 0

    def values(self, u: F64) -> dict[str, float]:
        out = dict(self.base)
        for name, value in zip(self.free, np.asarray(u) * self.scales, strict=True):
            out[name] = self.base.get(name, 0.0) + float(value)
        return out

    def points(self, values: dict[str, float]) -> F64:
        """(3, n) map positions of the touched points."""
        T, shift = apply_parameters(self.problem.T_init, values)
        q = _rotate(T[:3, :3], T[:3, 3], self.p)
        q = _lean(self._gait, values.get("lean", 0.0), q)
        M, c = (
            _chain_arrays(self.problem, self.touched, shift) if self.shift_is_free else self._outer
        )
        return _outer_apply(M, c, q)

    def entropy(self, values: dict[str, float]) -> float:
        d2 = _pair_d2(self.points(values), self.a, self.b)
        return rqe(kernel_sum_sq(d2, self.sigma, self.weights), self.n_terms)

    def __call__(self, u: F64) -> float:
        self.evaluations += 1
        return self.entropy(self.values(u))


def scanner_problem(
    points: F64,
    times: F64,
    trajectory: Trajectory,
    T_base_scanner: F64,
    *,
    grid_dt: float = 0.002,
    time_margin: float = 0.0,
) -> MountProblem:
    """The rotating scanner's calibration pool: ``x = T_map_base(t + δ) · T_base_scanner · p``.

    Points closer than ``time_margin`` seconds to the trajectory's ends (room for a time
    offset) or outside it are left out.
    """
    grid = PoseGrid.from_trajectory(trajectory, dt=grid_dt)
    times = np.asarray(times, dtype=np.float64)
    keep = (times >= grid.start + time_margin) & (times <= grid.end - time_margin)
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64)[keep])
    t = times[keep]

    def outer(idx: IntArray, shift: float) -> tuple[F64, F64]:
        m = grid.blended_components(np.clip(t[idx] + shift, grid.start, grid.end))
        return m[:9], m[9:]

    strength = gait_strength(trajectory.times, trajectory.translations)
    return MountProblem(
        pts,
        t,
        np.asarray(T_base_scanner, dtype=np.float64),
        outer,
        (grid.start, grid.end),
        gait=np.interp(t, trajectory.times, strength),
    )


def map_points(problem: MountProblem, values: dict[str, float], idx: IntArray | None = None) -> F64:
    """(n, 3) map positions of pool points ``idx`` (all by default) at parameter deltas."""
    if idx is None:
        idx = np.arange(len(problem.points), dtype=np.int64)
    T, shift = apply_parameters(problem.T_init, values)
    out = np.empty((len(idx), 3))
    block = 262144
    for a in range(0, len(idx), block):
        part = idx[a : a + block]
        M, c = _chain_arrays(problem, part, shift)
        q = _rotate(T[:3, :3], T[:3, 3], np.ascontiguousarray(problem.points[part].T))
        q = _lean(_centred_gait(problem, part), values.get("lean", 0.0), q)
        out[a : a + len(part)] = _outer_apply(M, c, q).T
    return out


def mount_entropy(
    problem: MountProblem,
    values: dict[str, float],
    query_idx: IntArray,
    *,
    sigma: float,
    radius_factor: float = 3.0,
    min_dt: float = 1.0,
    max_neighbours: int = 64,
    reference_voxel_factor: float = 1.0,
    seed: int = 0,
) -> float:
    """RQE of the pool at parameter deltas ``values``, with pairs searched afresh (the plain
    definition, for checks: e.g. lower at the truth than at the prior)."""
    xyz = map_points(problem, values)
    rng = np.random.default_rng(seed)
    ref = voxel_time_subset(xyz, problem.times, reference_voxel_factor * sigma, min_dt, rng)
    first, second, weights = neighbour_pairs(
        xyz,
        problem.times,
        query_idx,
        ref,
        radius=radius_factor * sigma,
        min_dt=min_dt,
        max_neighbours=max_neighbours,
        rng=rng,
    )
    return rqe_from_pairs(xyz, first, second, sigma, len(query_idx), weights)


class _Recorder:
    """Powell callback (new style: ``intermediate_result``) appending the entropy per iteration."""

    def __init__(self, history: list[float]) -> None:
        self.history = history

    def __call__(self, intermediate_result: object) -> None:
        self.history.append(float(getattr(intermediate_result, "fun", math.nan)))


def _bounds(
    free: Sequence[str], base: dict[str, float], limits: dict[str, float]
) -> list[tuple[float, float]]:
    out = []
    for name in free:
        kind, step = MOUNT_PARAMETERS[name]
        lim = limits[kind]
        centre = base.get(name, 0.0)
        out.append(((-lim - centre) / step, (lim - centre) / step))
    return out


@dataclass(frozen=True)
class CalibrationParams:
    """Plain parameters of `calibrate_mount` (the stage builds them from `CalibrateConfig`).

    parameters: which of `MOUNT_PARAMETERS` to estimate; sigmas: the coarse-to-fine kernel
    schedule in metres (radius = ``radius_factor``·σ); translation_sigma_max: translations join
    only at stages with σ ≤ this (a few cm of shift cannot be seen through a 20 cm kernel;
    rotations, the lean and the time offset, whose errors grow with range, are fixed first); min_dt: least
    time difference of a pair (s, about one scanner sweep); query_voxel / max_queries: the
    fixed query set (one per voxel of the prior cloud); max_neighbours: pairs kept per query;
    reference_voxel_factor: the reference set keeps one point per (factor·σ voxel, min_dt
    block); xtol / ftol: Powell's tolerances in its scaled units (1 = 1 cm / 0.5° / 2 ms) at the
    finest σ (coarser stages scale xtol with σ) and relative in H; a stage is repeated with
    fresh pairs (at most ``max_rounds`` times) until a round moves the points by less than
    ``move_tolerance``·σ (99th percentile); max_translation / max_rotation_deg /
    max_time_offset: largest |delta| per kind (m, deg, s); weak_ratio: threshold of the
    weak-direction test; max_evaluations: the budget of entropy evaluations.
    """

    parameters: tuple[str, ...] = ("x", "y", "z", "roll", "pitch", "yaw")
    sigmas: tuple[float, ...] = (0.2, 0.08, 0.03, 0.015)
    translation_sigma_max: float = 0.05
    radius_factor: float = 3.0
    min_dt: float = 1.0
    query_voxel: float = 0.05
    max_queries: int = 10000
    max_neighbours: int = 32
    reference_voxel_factor: float = 1.0
    xtol: float = 0.02
    ftol: float = 1e-6
    max_rounds: int = 4
    move_tolerance: float = 0.2
    max_evaluations: int = 3000
    max_translation: float = 0.25
    max_rotation_deg: float = 10.0
    max_time_offset: float = 0.05
    weak_ratio: float = 0.05
    hold_weak: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        # lists from a config become tuples (the dataclass is frozen and hashable)
        object.__setattr__(self, "parameters", tuple(self.parameters))
        object.__setattr__(self, "sigmas", tuple(self.sigmas))


def calibrate_mount(
    problem: MountProblem,
    params: CalibrationParams = CalibrationParams(),
    *,
    progress: Callable[[int], None] | None = None,
) -> CalibrationResult:
    """Calibrate one mount by minimising the closest-point RQE (module docstring; the
    parameters are `CalibrationParams`'). ``progress`` is called with the evaluations done."""
    parameters, sigmas = params.parameters, params.sigmas
    translation_sigma_max, radius_factor = params.translation_sigma_max, params.radius_factor
    min_dt, query_voxel, max_queries = params.min_dt, params.query_voxel, params.max_queries
    max_neighbours, reference_voxel_factor = params.max_neighbours, params.reference_voxel_factor
    xtol, ftol, max_rounds = params.xtol, params.ftol, params.max_rounds
    move_tolerance, max_evaluations = params.move_tolerance, params.max_evaluations
    weak_ratio, hold_weak, seed = params.weak_ratio, params.hold_weak, params.seed
    t_start = time.perf_counter()
    unknown = [p for p in parameters if p not in MOUNT_PARAMETERS]
    if unknown:
        raise StageError(
            f"unknown calibration parameter(s) {', '.join(unknown)} "
            f"(known: {', '.join(MOUNT_PARAMETERS)})"
        )
    if not parameters:
        raise StageError("no calibration parameters asked for")
    if "lean" in parameters and problem.gait is None:
        raise StageError("the carrier's lean needs the gait strength of the pool's points")
    if len(problem.points) < 100:
        raise StageError(f"too few points to calibrate ({len(problem.points)})")
    if not sigmas:
        raise StageError("the σ schedule is empty")
    lim = {
        "translation": params.max_translation,
        "rotation": params.max_rotation_deg,
        "time": params.max_time_offset,
    }
    names = tuple(p for p in _ORDER if p in parameters)
    rng = np.random.default_rng(seed)
    values: dict[str, float] = dict.fromkeys(names, 0.0)
    finest = min(sigmas)

    xyz0 = map_points(problem, values)
    queries = select_queries(xyz0, query_voxel, max_queries, rng)
    n_terms = len(queries)
    del xyz0
    notes: list[str] = []
    stages: list[StageRecord] = []
    evaluations = 0

    def objective_at(vals: dict[str, float], sigma: float, names: Sequence[str]) -> _Objective:
        xyz = map_points(problem, vals)
        ref = voxel_time_subset(xyz, problem.times, reference_voxel_factor * sigma, min_dt, rng)
        a, b, w = neighbour_pairs(
            xyz,
            problem.times,
            queries,
            ref,
            radius=radius_factor * sigma,
            min_dt=min_dt,
            max_neighbours=max_neighbours,
            rng=rng,
        )
        if len(a) == 0:
            raise StageError(
                f"no closest-point pairs at σ = {sigma} m: the passes over the scene do not "
                "overlap (is the trajectory right, and min_dt shorter than the survey?)"
            )
        return _Objective(problem, a, b, w, sigma, n_terms, vals, names)

    def enters(name: str, sigma: float) -> bool:
        kind = MOUNT_PARAMETERS[name][0]
        return kind in ("rotation", "time") or sigma <= translation_sigma_max or sigma == finest

    curvature: dict[str, float] = {}
    held: list[str] = []
    tested: set[str] = set()

    for sigma in sigmas:
        t_stage = time.perf_counter()
        active = [p for p in names if enters(p, sigma)]
        if not active:
            continue
        # weak-direction test for the parameters entering now: curvature of H at the current
        # estimate along each, against the strongest of its kind
        entering = [p for p in active if p not in tested]
        stage_evals = 0
        if entering:
            probe = objective_at(values, sigma, entering)
            h0 = probe(np.zeros(len(entering)))
            for k, name in enumerate(entering):
                e = np.zeros(len(entering))
                e[k] = 1.0
                step = MOUNT_PARAMETERS[name][1]
                curvature[name] = float((probe(e) + probe(-e) - 2.0 * h0) / step**2)
            stage_evals += probe.evaluations
            tested.update(entering)
            if hold_weak:
                for name in entering:
                    kind = MOUNT_PARAMETERS[name][0]
                    peers = [curvature[p] for p in entering if MOUNT_PARAMETERS[p][0] == kind]
                    if len(peers) > 1 and curvature[name] <= weak_ratio * max(peers):
                        held.append(name)
        free = tuple(p for p in active if p not in held)
        if not free:
            evaluations += stage_evals
            continue
        history: list[float] = []
        rounds = 0
        pairs = touched = 0
        stage_xtol = xtol * max(sigma / finest, 1.0)
        stage_ftol = ftol * max(sigma / finest, 1.0)
        while rounds < max_rounds:
            rounds += 1
            objective = objective_at(values, sigma, free)
            pairs, touched = len(objective.a), len(objective.touched)
            u0 = np.zeros(len(free))
            h_start = objective(u0)
            if not history:
                history.append(h_start)

            budget = max(max_evaluations - evaluations - stage_evals, 10)
            res = minimize(
                objective,
                u0,
                method="Powell",
                bounds=_bounds(free, values, lim),
                callback=_Recorder(history),
                options={
                    "direc": np.eye(len(free)),
                    "xtol": stage_xtol,
                    "ftol": stage_ftol,
                    "maxfev": budget,
                },
            )
            stage_evals += objective.evaluations
            if progress is not None:
                progress(objective.evaluations)
            new_values = objective.values(res.x)
            moved = np.linalg.norm(objective.points(new_values) - objective.points(values), axis=0)
            values = new_values
            move = float(np.percentile(moved, 99)) if len(moved) else 0.0
            logger.debug(
                "σ=%.3f round %d (%s): H %.5f → %.5f, %d evaluations, 99%% move %.4f m",
                sigma,
                rounds,
                ",".join(free),
                h_start,
                float(res.fun),
                objective.evaluations,
                move,
            )
            if move < move_tolerance * sigma:
                break
            if evaluations + stage_evals >= max_evaluations:
                break
        evaluations += stage_evals
        stages.append(
            StageRecord(
                sigma=float(sigma),
                radius=float(radius_factor * sigma),
                rounds=rounds,
                pairs=pairs,
                points_touched=touched,
                evaluations=stage_evals,
                entropy=history,
                wall_s=time.perf_counter() - t_stage,
                values=dict(values),
            )
        )
        if evaluations >= max_evaluations:
            notes.append(f"stopped at the evaluation budget ({max_evaluations})")
            break

    if held:
        notes.append(
            "held at the prior (entropy curvature below "
            f"{weak_ratio:g}× the strongest of its kind, i.e. unobservable from this survey): "
            + ", ".join(held)
        )
    free_all = tuple(p for p in names if p not in held)
    T_final, shift = apply_parameters(problem.T_init, values)
    if values.get("lean"):  # the lean at the mean gait back out of the mount (class docstring)
        turn = np.eye(4)
        turn[:3, :3] = Rotation.from_rotvec(
            [0.0, -math.radians(values["lean"]) * problem.mean_gait, 0.0]
        ).as_matrix()
        T_final = turn @ T_final
    return CalibrationResult(
        T_init=np.asarray(problem.T_init, dtype=np.float64),
        T_final=T_final,
        time_offset=shift,
        parameters=names,
        free=free_all,
        held=tuple(held),
        values_final=values,
        curvature=curvature,
        stages=stages,
        evaluations=evaluations,
        wall_s=time.perf_counter() - t_start,
        queries=len(queries),
        pool_points=len(problem.points),
        notes=notes,
    )
