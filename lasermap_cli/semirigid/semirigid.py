"""Semi-rigid SLAM: one 6-DoF pose per scanner slice, all optimised together.

Elseberg, Borrmann, Nüchter, "6DOF semi-rigid SLAM for mobile scanning", IROS 2012, and
"Algorithmic solutions for computing precise maximum likelihood 3D point clouds from mobile laser
scanning platforms", Remote Sensing 5(11), 2013; paper 002 §4.2–4.4. Two steps:

1. (optional) globally consistent scan matching (LUM, paper 002 eq. 5, `consistent.lum_links`)
   over sections of ~100 slices treated rigidly, their corrections spread linearly to the slices
   in between;
2. the semi-rigid solve over every slice: point-to-plane terms between closest points recorded
   at least ``min_separation`` apart (the target on a flat patch of its own pass), terms between
   consecutive slices that keep their original relative motion (a random walk of the
   correction, σ·√Δt about the rig, σ per axis: tight in x, y, yaw, which the planar SLAM got
   right, loose in z, roll, pitch, which the gait moves), for a walking carrier an oscillator
   prior at the gait's frequencies on the tilt and height (`gait`: the sway and nod carry on
   where the scan line cannot see them), a weak prior holding each rig position near the input
   trajectory, and a horizontal floor plane (an extra node whose height is free) that every
   slice links to (§4.4). Block-tridiagonal plus links, solved by preconditioned conjugate
   gradients (`linear`), re-paired in an outer loop until the steps become negligible or the
   pair RMS stops falling.

Both steps are outer iterations of one `Refinement`: pair, build the normal equations, then the
one shared step (`Refinement.step`: gauge → solve → floor → apply).

The unknowns are corrections ``C_i`` (rigid motions of the map) per slice: the refined pose is
``T_i = C_i · T0_i``. A point keeps the input trajectory interpolated at its own time (the motion
inside a slice) and moves with the blend ``(1 − α) C_i + α C_i+1`` of the corrections of the two
slices around that time — as the exported cloud interpolates the refined poses, and so that the
gait's turn within a slice (up to ¼° at the step frequency) is not forced into one rigid
correction; the blend is linear in the twists, so its Jacobian is exact. The gauge is the
first slice's x, y and yaw (the floor fixes roll and pitch, the position prior the height); without
a floor, the whole first pose.
"""

from __future__ import annotations

import itertools
import logging
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.errors import StageError
from lasermap_cli.geometry.bounds import column_min
from lasermap_cli.semirigid.coarse import CoarseResult, coarse_register
from lasermap_cli.semirigid.consistent import lum_links
from lasermap_cli.semirigid.gait import GaitPrior, estimate_step_frequency
from lasermap_cli.semirigid.ground import estimate_floor_height, floor_candidates
from lasermap_cli.semirigid.linear import Blend, NormalEquations, point_jacobians
from lasermap_cli.semirigid.pairs import (
    closest_pairs,
    estimate_normals,
    neighbourhoods,
    time_blocks,
)
from lasermap_cli.semirigid.params import RefineParams
from lasermap_cli.semirigid.poses import (
    apply_twists,
    blend_points,
    interpolate_points,
    node_interval,
)
from lasermap_cli.semirigid.robust import robust_scale, robust_weights
from lasermap_cli.semirigid.sections import (
    nearest_section,
    section_representatives,
    spread_section_twists,
    voxel_subsample,
)
from lasermap_cli.semirigid.terms import (
    chain_terms,
    count_links,
    gauge_terms,
    ground_terms,
    position_prior,
)

__all__ = ["IterationStats", "RefineParams", "RefineResult", "Refinement", "refine_trajectory"]

logger = logging.getLogger(__name__)
F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


@dataclass(frozen=True)
class IterationStats:
    """Figures of one outer iteration (``stage`` is ``sections`` or ``semirigid``).

    ``rms_m``: RMS of the (point-to-point for sections, point-to-plane for semirigid) pair
    residuals before the step; ``robust_scale_m``: σ of the robust kernel; ``downweighted``:
    fraction of pairs with weight < 0.5; ``max_step_m/deg``: largest pose change of the step."""

    stage: str
    iteration: int
    links: int
    pairs: int
    ground_pairs: int
    rms_m: float
    robust_scale_m: float
    mean_weight: float
    downweighted: float
    max_step_m: float
    max_step_deg: float
    wall_s: float

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def small_step(self, params: RefineParams) -> bool:
        """No pose moved more than ``tolerance_m`` nor turned more than ``tolerance_deg``."""
        return self.max_step_m < params.tolerance_m and self.max_step_deg < params.tolerance_deg

    @classmethod
    def measure(
        cls,
        stage: str,
        iteration: int,
        *,
        links: int,
        pairs: int,
        ground_pairs: int,
        residuals: NDArray[np.float64],
        robust_scale_m: float,
        weights: NDArray[np.float64],
        twists: NDArray[np.float64],
        started: float,
    ) -> IterationStats:
        """The figures of an iteration from its residuals, robust weights and pose steps."""
        step_m, step_deg = _max_step(twists)
        return cls(
            stage,
            iteration,
            links,
            pairs,
            ground_pairs,
            float(np.sqrt(np.mean(residuals**2))) if len(residuals) else 0.0,
            robust_scale_m,
            float(weights.mean()) if len(weights) else 1.0,
            float((weights < 0.5).mean()) if len(weights) else 0.0,
            step_m,
            step_deg,
            time.perf_counter() - started,
        )


@dataclass(frozen=True)
class RefineResult:
    """Refined poses ``T_map_base`` (N, 4, 4) at ``node_times`` and what it took."""

    node_times: F64
    poses: F64
    iterations: list[IterationStats] = field(default_factory=list)
    floor_height: float | None = None
    points_sections: int = 0
    points_semirigid: int = 0
    converged: bool = False
    gait_step_hz: float | None = None
    coarse: CoarseResult | None = None  # the coarse step's section graph (None: not run)


def _max_step(xi: F64) -> tuple[float, float]:
    if len(xi) == 0:
        return 0.0, 0.0
    return (
        float(np.linalg.norm(xi[:, :3], axis=1).max()),
        float(np.degrees(np.linalg.norm(xi[:, 3:], axis=1).max())),
    )


@dataclass(frozen=True)
class PointSample:
    """A subsample of the points as the input trajectory places them (centred map frame):
    positions ``map`` (P, 3), log ``times`` (P,), ``nodes`` (P,) their slices, and ``rig``
    (P, 3) the rig origin at each point's time."""

    map: F64
    times: F64
    nodes: I64
    rig: F64

    def __len__(self) -> int:
        return len(self.times)


# points placed and voxel-sampled at a time (≈175 MB of temporaries)
SAMPLE_CHUNK_POINTS = 1_000_000


def _samples(
    points_base: F64,
    times: F64,
    nodes: I64,
    node_times: F64,
    R0: F64,
    t0: F64,
    params: RefineParams,
) -> tuple[PointSample, PointSample]:
    """The section and the semi-rigid samples (`voxel_subsample` per section, per slice) of the
    points placed by the input poses, placed and sampled in pieces of whole sections so that
    memory holds one piece, not a copy of the survey (slices in order; otherwise at once). The
    voxels are aligned on the minimum corner of all the placed points, whatever the piece: the
    sample of sampling at once, point for point (a grid of another phase moved the evaluated
    rotation RMSE by up to 0.03° and the cloud's share within 2 cm by about one point)."""
    every = max(params.section_every, 1)
    sections = nodes // every
    starts = np.flatnonzero(np.diff(sections)) + 1  # the first point of each section
    if len(starts) == 0 or np.any(np.diff(nodes) < 0):
        cuts = [0, len(nodes)]
    else:
        marks = np.arange(SAMPLE_CHUNK_POINTS, len(nodes), SAMPLE_CHUNK_POINTS)
        cut = starts[np.minimum(np.searchsorted(starts, marks), len(starts) - 1)]
        cuts = sorted({0, len(nodes), *(int(c) for c in cut)})
    # the cells start at the placed points' minimum corner (as sampling them at once did), found
    # by a first pass: one more placing (≈5 % of the refinement's CPU) for the same sample
    origin = np.full(3, np.inf)
    for lo, hi in itertools.pairwise(cuts):
        world = interpolate_points(node_times, R0, t0, times[lo:hi], points_base[lo:hi])
        origin = np.minimum(origin, column_min(world))
    plans = [
        (sections, params.section_voxel, params.section_iterations > 0),
        (nodes, params.semirigid_voxel, True),
    ]
    picked: list[list[I64]] = [[], []]
    placed: list[list[F64]] = [[], []]
    for lo, hi in itertools.pairwise(cuts):
        world = interpolate_points(node_times, R0, t0, times[lo:hi], points_base[lo:hi])
        for k, (groups, voxel, wanted) in enumerate(plans):
            if wanted:
                sel = voxel_subsample(world, groups[lo:hi], voxel, origin)
                picked[k].append(sel + lo)
                placed[k].append(world[sel])
    out = []
    for sel_parts, map_parts in zip(picked, placed, strict=True):
        sel = np.concatenate([*sel_parts, np.zeros(0, np.int64)])
        world = np.concatenate([*map_parts, np.zeros((0, 3))])
        tp = times[sel]
        rig = interpolate_points(node_times, R0, t0, tp, np.zeros((len(sel), 3)))
        out.append(PointSample(world, tp, nodes[sel], rig))
    return out[0], out[1]


class Refinement:
    """The refinement problem and its state.

    Owns the input trajectory (``R0``, ``t0`` in the map frame centred on the mean rig position
    ``centre``), the point samples of both steps, the floor height, the gait prior and the
    corrections ``C_i = (R_i, t_i)`` being estimated (identity at the start). Each outer
    iteration (`sections_iteration`, `semirigid_iteration`) pairs the points as the current
    corrections place them, builds the normal equations and takes one `step`."""

    def __init__(
        self,
        points_base: F64,
        times: F64,
        node_of_point: I64,
        node_times: F64,
        poses: F64,
        params: RefineParams,
    ) -> None:
        self.params = p = params
        self.node_times = node_times
        self.n_nodes = n = len(node_times)
        self.centre = poses[:, :3, 3].mean(axis=0)
        self.R0 = poses[:, :3, :3].copy()
        self.t0 = poses[:, :3, 3] - self.centre
        self.R = np.repeat(np.eye(3)[None], n, axis=0)
        self.t = np.zeros((n, 3))
        tilt, yaw = np.radians(p.smooth_tilt_deg), np.radians(p.smooth_yaw_deg)
        self.smooth = np.array(
            [p.smooth_horizontal, p.smooth_horizontal, p.smooth_vertical, tilt, tilt, yaw]
        )
        # points: subsampled per section and voxel (each pass keeps its own sample)
        self.sections, self.semirigid = _samples(
            points_base, times, node_of_point, node_times, self.R0, self.t0, p
        )
        self.reps = section_representatives(n, p.section_every)
        self.section_of_point = nearest_section(self.sections.nodes, self.reps)
        # semi-rigid points move with the corrections of the two slices around their own time
        lo, alpha = node_interval(node_times, self.semirigid.times)
        self.blend = Blend(lo.astype(np.int64), alpha)
        self.floor_z = self._initial_floor()
        # the floor levels the cloud; z is then held by the position prior
        self.gauge: tuple[int, ...] = (0, 1, 2, 3, 4, 5) if self.floor_z is None else (0, 1, 5)
        self.step_hz = (
            estimate_step_frequency(node_times, self.R0, self.t0)
            if p.gait_step_hz == "auto"
            else p.gait_step_hz
        )
        self.gait = (
            None
            if self.step_hz is None
            else GaitPrior.build(
                node_times,
                self.R0,
                self.t0,
                self.step_hz,
                sigma_tilt=np.radians(p.gait_tilt_sigma_deg),
                sigma_height=p.gait_height_sigma,
            )
        )
        self._around: I64 | None = None

    # --- placing points by the current corrections
    def placed(self, points: F64, nodes: I64) -> F64:
        """Map positions of ``points`` each moved by its own slice's correction."""
        return np.einsum("nij,nj->ni", self.R[nodes], points) + self.t[nodes]

    def blended(self, points: F64) -> F64:
        """Map positions of the semi-rigid ``points``: the blend of the two corrections."""
        assert self.blend.alpha is not None
        return blend_points(self.R, self.t, self.blend.lo, self.blend.alpha, points)

    # --- the floor
    def _initial_floor(self) -> float | None:
        """The floor height in the centred frame: given, estimated below the rig, or None."""
        p = self.params
        if not p.ground:
            return None
        if p.floor_height is not None:
            return float(p.floor_height) - float(self.centre[2])
        s = self.semirigid
        cand = floor_candidates(s.map, s.rig, radius=p.ground_radius, below=p.ground_below)
        floor_z = estimate_floor_height(s.map[cand])
        if floor_z is None:
            logger.warning("no floor found below the rig; ground constraint off")
        return floor_z

    def _floor_points(self, world: F64, rig: F64, distance: float) -> I64:
        """Indices of the points where the floor is expected and within ``distance`` of it."""
        assert self.floor_z is not None
        p = self.params
        cand = floor_candidates(world, rig, radius=p.ground_radius, below=p.ground_below)
        cand &= np.abs(world[:, 2] - self.floor_z) < distance
        return np.flatnonzero(cand)

    # --- the shared parts of both steps
    def equations(self, nodes: int, *, chain: int | None = None) -> NormalEquations:
        """Empty normal equations over ``nodes`` twists, and the floor's node when there is one."""
        return NormalEquations(nodes + (1 if self.floor_z is not None else 0), chain=chain)

    def motion_terms(self, eq: NormalEquations, nodes: I64 | None = None) -> None:
        """The slice chain, the gait prior (every slice only) and the position prior over the
        corrections of ``nodes`` (the section representatives), or of every slice (None)."""
        p = self.params
        if nodes is None:
            R, t, t0, dt = self.R, self.t, self.t0, np.diff(self.node_times)
        else:
            R, t, t0, dt = (
                self.R[nodes],
                self.t[nodes],
                self.t0[nodes],
                np.diff(self.node_times[nodes]),
            )
        chain_terms(eq, R, t, t0[:-1], dt, self.smooth)
        if nodes is None and self.gait is not None:
            self.gait.add_terms(eq, R, t)
        if p.prior_translation > 0:
            position_prior(eq, R, t, t0, p.prior_translation)

    def step(self, eq: NormalEquations, spread: Callable[[F64], F64] | None = None) -> F64:
        """One Gauss–Newton step: gauge → solve → floor → apply.

        Fixes the gauge, solves ``eq`` for the twists, moves the floor by its node's height
        (unless the floor height was given) and applies the twists to the corrections —
        ``spread`` maps them to every slice (the sections' hat functions) where ``eq`` holds
        fewer nodes. Returns the twists of the nodes of ``eq`` without the floor's."""
        gauge_terms(eq, self.gauge)
        xi = eq.solve(rtol=self.params.solver_tolerance)
        if self.floor_z is not None:
            if self.params.floor_height is None:
                self.floor_z += float(xi[-1, 2])
            xi = xi[:-1]
        self.R, self.t = apply_twists(self.R, self.t, xi if spread is None else spread(xi))
        return xi

    # --- step 1: globally consistent scan matching over sections (LUM, paper 002 eq. 5)
    def sections_iteration(self, iteration: int) -> IterationStats:
        """Pair the section points, link the sections (`lum_links`), and step."""
        clock = time.perf_counter()
        p, s, reps = self.params, self.sections, self.reps
        world = self.placed(s.map, s.nodes)
        ia, ib, dist = closest_pairs(
            world,
            s.times,
            max_distance=p.match_distance,
            min_separation=p.min_separation,
            workers=p.workers,
        )
        scale = robust_scale(dist, floor=p.min_sigma)
        w = robust_weights(dist, scale, p.robust_kernel, p.robust_c)
        sec = self.section_of_point
        links, _sigma = lum_links(
            sec[ia],
            sec[ib],
            world[ia],
            world[ib],
            w,
            min_pairs=p.section_min_pairs,
            min_sigma=p.min_sigma,
        )
        eq = self.equations(len(reps))
        eq.add_links(links.lo, links.hi, links.info, links.grad)
        n_ground = self._section_floor_terms(eq, world)
        self.motion_terms(eq, reps)
        xi = self.step(eq, lambda x: spread_section_twists(x, reps, self.n_nodes))
        return IterationStats.measure(
            "sections",
            iteration,
            links=len(links.lo),
            pairs=len(ia),
            ground_pairs=n_ground,
            residuals=dist,
            robust_scale_m=scale,
            weights=w,
            twists=xi,
            started=clock,
        )

    def _section_floor_terms(self, eq: NormalEquations, world: F64) -> int:
        """Floor terms of the sections seeing enough of it; returns how many points link."""
        if self.floor_z is None:
            return 0
        p, s, sec = self.params, self.sections, self.section_of_point
        g = self._floor_points(world, self.placed(s.rig, s.nodes), p.match_distance)
        if len(g) <= 100:
            return 0
        rz = world[g, 2] - self.floor_z
        gs = robust_scale(rz, floor=p.min_sigma)
        gw = robust_weights(rz, gs, p.robust_kernel, p.robust_c) / gs**2
        counts = np.bincount(sec[g], minlength=len(self.reps))
        ok = counts[sec[g]] >= min(p.section_min_pairs, 50)
        ground_terms(eq, Blend(sec[g][ok]), world[g][ok], self.floor_z, gw[ok])
        return int(ok.sum())

    # --- step 2: the semi-rigid solve over every slice pose
    def _neighbourhoods(self) -> I64:
        """Each semi-rigid point's neighbours in its own time block, fixed at the first use: a
        pair's target must lie on a flat patch of its own pass (inside a block the refinement
        moves points almost rigidly; their flatness is re-evaluated, as the gait's deformation
        of a block is taken out)."""
        if self._around is None:
            p, s = self.params, self.semirigid
            self._around = neighbourhoods(
                self.blended(s.map),
                time_blocks(s.times, p.min_separation),
                neighbours=p.normal_neighbours,
                workers=p.workers,
            )
        return self._around

    def semirigid_iteration(self, iteration: int) -> IterationStats:
        """Pair every slice's points (point-to-plane on flat targets), add the floor, the
        motion terms, and step."""
        clock = time.perf_counter()
        p, s, blend = self.params, self.semirigid, self.blend
        around = self._neighbourhoods()
        world = self.blended(s.map)
        ia, ib, _ = closest_pairs(
            world,
            s.times,
            max_distance=p.semirigid_match_distance,
            min_separation=p.min_separation,
            workers=p.workers,
        )
        g = np.zeros(0, np.int64)
        if self.floor_z is not None:
            g = self._floor_points(world, self.blended(s.rig), p.semirigid_match_distance)
        # normals and flatness of the points that need them: pair targets, floor candidates
        wanted = np.zeros(len(world), bool)
        wanted[ib] = True
        wanted[g] = True
        need = np.flatnonzero(wanted)
        normals = np.zeros_like(world)
        flat = np.zeros(len(world), bool)
        normals[need], planarity = estimate_normals(world, around[need])
        flat[need] = planarity >= p.min_planarity
        ia, ib = ia[flat[ib]], ib[flat[ib]]
        g = g[flat[g] & (np.abs(normals[g, 2]) > 0.9)]
        nb = normals[ib]
        r0 = np.einsum("ij,ij->i", nb, world[ia] - world[ib])
        scale = robust_scale(r0, floor=p.min_sigma)
        rw = robust_weights(r0, scale, p.robust_kernel, p.robust_c)
        J = point_jacobians(nb, 0.5 * (world[ia] + world[ib]))
        assert blend.alpha is not None
        eq = self.equations(self.n_nodes, chain=self.n_nodes)
        eq.add_blended_terms(
            Blend(blend.lo[ia], blend.alpha[ia]),
            Blend(blend.lo[ib], blend.alpha[ib]),
            J,
            r0,
            rw / scale**2,
        )
        n_links = count_links(s.nodes[ia], s.nodes[ib], self.n_nodes)
        if self.floor_z is not None and len(g) > 100:
            rz = world[g, 2] - self.floor_z
            gw = robust_weights(rz, scale, p.robust_kernel, p.robust_c) / scale**2
            ground_terms(eq, Blend(blend.lo[g], blend.alpha[g]), world[g], self.floor_z, gw)
        self.motion_terms(eq)
        xi = self.step(eq)
        return IterationStats.measure(
            "semirigid",
            iteration,
            links=n_links,
            pairs=len(ia),
            ground_pairs=len(g),
            residuals=r0,
            robust_scale_m=scale,
            weights=rw,
            twists=xi,
            started=clock,
        )

    # --- the outcome
    def poses(self) -> F64:
        """The refined ``T_map_base`` (N, 4, 4): ``C_i · T0_i`` back in the uncentred map."""
        out = np.zeros((self.n_nodes, 4, 4))
        out[:, :3, :3] = np.einsum("nij,njk->nik", self.R, self.R0)
        out[:, :3, 3] = np.einsum("nij,nj->ni", self.R, self.t0) + self.t + self.centre
        out[:, 3, 3] = 1.0
        return out

    def floor_height(self) -> float | None:
        """The floor's map z (None without the ground constraint)."""
        return None if self.floor_z is None else self.floor_z + float(self.centre[2])


def _check_inputs(points_base: F64, node_times: F64, params: RefineParams) -> None:
    if len(node_times) < 2:
        raise StageError("refinement needs at least two scanner slices")
    if len(points_base) == 0:
        raise StageError("refinement needs points; the slices are empty")
    if np.any(np.diff(node_times) <= 0):
        raise StageError("slice times are not strictly increasing")
    hz = params.gait_step_hz
    if not (hz is None or hz == "auto") and not (isinstance(hz, (int, float)) and hz > 0):
        raise StageError(f"the gait's step frequency must be positive, auto or None, not {hz!r}")


def refine_trajectory(
    points_base: F64,
    times: F64,
    node_of_point: I64,
    node_times: F64,
    poses: F64,
    params: RefineParams,
    *,
    progress: Callable[[int], None] | None = None,
) -> RefineResult:
    """Deform the trajectory in 6 DoF until the cloud agrees with itself.

    points_base: (P, 3) points in base_link (the scanner extrinsic applied); times: (P,) their
    log times; node_of_point: (P,) the slice each point belongs to (index into ``node_times``);
    node_times: (N,) one time per slice, increasing; poses: (N, 4, 4) initial ``T_map_base`` at
    ``node_times``. Distances in metres, times in seconds. ``progress`` is advanced once per
    outer iteration (``section_iterations + semirigid_iterations`` in all, fewer when converged
    early; the coarse step, ``params.coarse``, does not advance it). Returns the refined poses
    at ``node_times`` with per-iteration figures and, with the coarse step, its section graph
    (`RefineResult.coarse`).
    """
    node_times = np.asarray(node_times, np.float64)
    _check_inputs(points_base, node_times, params)
    coarse = None
    if params.coarse:
        coarse = coarse_register(
            points_base, np.asarray(node_of_point, np.int64), node_times, poses, params
        )
        poses = coarse.poses
    problem = Refinement(
        points_base, times, np.asarray(node_of_point, np.int64), node_times, poses, params
    )
    logger.info(
        "refine: %d slices, %d points (%d for sections, %d semi-rigid), floor %s, gait %s",
        problem.n_nodes,
        len(points_base),
        len(problem.sections),
        len(problem.semirigid),
        "off" if problem.floor_z is None else f"{problem.floor_height():.3f} m",
        "off" if problem.step_hz is None else f"{problem.step_hz:.2f} steps/s",
    )
    history: list[IterationStats] = []

    def record(stats: IterationStats) -> None:
        """Keep an outer iteration's figures, log them and advance the progress bar."""
        history.append(stats)
        logger.debug("refine %s", stats)
        if progress is not None:
            progress(1)

    for it in range(params.section_iterations):
        stats = problem.sections_iteration(it)
        record(stats)
        if stats.small_step(params):
            break
    converged = False
    previous_rms: float | None = None
    for it in range(params.semirigid_iterations):
        stats = problem.semirigid_iteration(it)
        record(stats)
        # converged: the steps are negligible, or the last one barely lowered the residuals
        stalled = (
            previous_rms is not None and stats.rms_m > (1.0 - params.rms_tolerance) * previous_rms
        )
        if stats.small_step(params) or stalled:
            converged = True
            break
        previous_rms = stats.rms_m
    return RefineResult(
        node_times=node_times,
        poses=problem.poses(),
        iterations=history,
        floor_height=problem.floor_height(),
        points_sections=len(problem.sections),
        points_semirigid=len(problem.semirigid),
        converged=converged,
        gait_step_hz=problem.step_hz,
        coarse=coarse,
    )
