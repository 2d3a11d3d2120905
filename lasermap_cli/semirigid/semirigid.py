"""Semi-rigid SLAM: one 6-DoF pose per scanner slice, all optimised together.

Elseberg, Borrmann, Nüchter, "6DOF semi-rigid SLAM for mobile scanning", IROS 2012, and
"Algorithmic solutions for computing precise maximum likelihood 3D point clouds from mobile laser
scanning platforms", Remote Sensing 5(11), 2013. Two steps:

1. (optional) globally consistent scan matching (LUM, `consistent.lum_links`) over sections of
   ~100 slices treated rigidly, their corrections spread linearly to the slices in between;
2. the semi-rigid solve over every slice: point-to-plane terms between closest points recorded
   at least ``min_separation`` apart (the target on a flat patch of its own pass), terms between
   consecutive slices that keep their original relative motion (a random walk of the
   correction, σ·√Δt about the rig, σ per axis: tight in x, y, yaw, which the planar SLAM got
   right, loose in z, roll, pitch, which the gait moves), for a walking carrier an oscillator
   prior at the gait's frequencies on the tilt and height (`gait`: the sway and nod carry on
   where the scan line cannot see them), a weak prior holding each rig position near the input
   trajectory, and a horizontal floor plane (an extra node whose height is free) that every
   slice links to. Block-tridiagonal plus links, solved by preconditioned conjugate
   gradients (`linear`), re-paired in an outer loop until the steps become negligible or the
   pair RMS stops falling.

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

import logging
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.errors import StageError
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
from lasermap_cli.semirigid.poses import (
    apply_twists,
    correction_steps,
    interpolate_points,
    node_interval,
)
from lasermap_cli.semirigid.robust import RobustKernel, robust_scale, robust_weights
from lasermap_cli.semirigid.sections import (
    nearest_section,
    section_representatives,
    spread_section_twists,
    voxel_subsample,
)

__all__ = ["IterationStats", "RefineResult", "refine_trajectory"]

logger = logging.getLogger(__name__)
F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

_GAUGE_WEIGHT = 1e12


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


def _max_step(xi: F64) -> tuple[float, float]:
    if len(xi) == 0:
        return 0.0, 0.0
    return (
        float(np.linalg.norm(xi[:, :3], axis=1).max()),
        float(np.degrees(np.linalg.norm(xi[:, 3:], axis=1).max())),
    )


def _gauge(eq: NormalEquations, components: tuple[int, ...]) -> None:
    info = np.zeros((1, 6, 6))
    for c in components:
        info[0, c, c] = _GAUGE_WEIGHT
    eq.add_unary(np.zeros(1, np.int64), info, np.zeros((1, 6)))


def _local_steps(R: F64, t: F64, pivots: F64) -> tuple[F64, F64]:
    """Steps ``d_i = Log(C_i⁻¹ C_{i+1})`` of consecutive corrections about the rig positions
    ``p_i`` and the matrices ``A_i = [[I, −[p_i]×], [0, I]]`` taking a map-frame twist to one
    about ``p_i`` — so that a rotation of the rig about itself is not penalised as a large
    translation of the map origin."""
    RD = np.einsum("nji,njk->nik", R[:-1], R[1:])
    tD = np.einsum("nji,nj->ni", R[:-1], t[1:] - t[:-1])
    d = np.concatenate(
        [np.einsum("nij,nj->ni", RD, pivots) + tD - pivots, correction_steps(R, t)[:, 3:]], axis=1
    )
    A = np.repeat(np.eye(6)[None], len(pivots), axis=0)
    p = pivots
    A[:, 0, 4], A[:, 0, 5] = p[:, 2], -p[:, 1]
    A[:, 1, 3], A[:, 1, 5] = -p[:, 2], p[:, 0]
    A[:, 2, 3], A[:, 2, 4] = p[:, 1], -p[:, 0]
    return d, A


def _chain(eq: NormalEquations, R: F64, t: F64, pivots: F64, dt: F64, sigma: F64) -> None:
    """Terms keeping consecutive nodes' original relative motion: ``e_iᵀ Λ_i e_i`` with
    ``e_i = A_i(ξ_{i+1} − ξ_i) + d_i``, ``Λ_i = diag(1/(σ²Δt_i))`` (a random walk of the
    correction, ``σ`` per map axis: x, y, z, then rotations about x, y, z), both taken about
    the rig position (`_local_steps`)."""
    n = len(dt)
    if n == 0:
        return
    d, A = _local_steps(R, t, pivots)
    lam = 1.0 / (np.maximum(dt, 1e-6)[:, None] * np.asarray(sigma, np.float64) ** 2)
    info = np.einsum("nki,nk,nkj->nij", A, lam, A)
    grad = -np.einsum("nki,nk,nk->ni", A, lam, d)
    lo = np.arange(n, dtype=np.int64)
    # residual −A(ξ_lo − ξ_hi) + d: J = −A, r = d → info AᵀΛA, grad −AᵀΛd
    eq.add_links(lo, lo + 1, info, grad)


def _position_prior(eq: NormalEquations, R: F64, t: F64, t0: F64, sigma: float) -> None:
    """Weak terms ``|p_i − p0_i|²/σ²`` holding each rig position near the initial trajectory's
    (the planar SLAM is globally consistent in x, y; its constant height is the mean height):
    this anchors the slow modes the cloud cannot see — sliding along a corridor, a common height
    — while σ of a few cm leaves the gait's centimetre bob and sway to the point terms."""
    p = np.einsum("nij,nj->ni", R, t0) + t
    r = p - t0
    J = np.zeros((len(p), 3, 6))
    J[:, :, :3] = np.eye(3)
    # δp = δt + ω × p = δt − [p]× ω
    J[:, 0, 4], J[:, 0, 5] = p[:, 2], -p[:, 1]
    J[:, 1, 3], J[:, 1, 5] = -p[:, 2], p[:, 0]
    J[:, 2, 3], J[:, 2, 4] = p[:, 1], -p[:, 0]
    w = 1.0 / sigma**2
    eq.add_unary(
        np.arange(len(p), dtype=np.int64),
        w * np.einsum("nki,nkj->nij", J, J),
        w * np.einsum("nki,nk->ni", J, r),
    )


def _ground_terms(
    eq: NormalEquations, slices: Blend, points: F64, floor_z: float, weights: F64
) -> None:
    """Point-to-plane terms ``w ((z − h) + J(ξ_slices − ξ_floor))²``, ``J = [e_z, u × e_z]``,
    to the floor plane: an extra node (the last) whose height is free and whose other
    components are held, so the plane levels the cloud while its height follows the position
    prior. ``slices``: the node (or the blend of two) each point moves with."""
    n = np.zeros_like(points)
    n[:, 2] = 1.0
    J = point_jacobians(n, points)
    floor = Blend(np.full(len(points), eq.n - 1, dtype=np.int64))
    eq.add_blended_terms(slices, floor, J, points[:, 2] - floor_z, weights)
    hold = np.zeros((1, 6, 6))
    for c in (0, 1, 3, 4, 5):
        hold[0, c, c] = _GAUGE_WEIGHT
    eq.add_unary(np.array([eq.n - 1]), hold, np.zeros((1, 6)))


def _count_links(a: I64, b: I64, n: int) -> int:
    """Distinct slice pairs among point pairs (slices ``a[k]``, ``b[k]``)."""
    keep = a != b
    key = np.sort(np.minimum(a, b)[keep] * n + np.maximum(a, b)[keep])
    return int(len(key) > 0) + int(np.count_nonzero(key[1:] != key[:-1]))


def refine_trajectory(
    points_base: F64,
    times: F64,
    node_of_point: I64,
    node_times: F64,
    poses: F64,
    *,
    section_every: int = 100,
    section_min_pairs: int = 250,
    section_iterations: int = 0,
    section_voxel: float = 0.2,
    match_distance: float = 0.25,
    min_separation: float = 1.5,
    semirigid_iterations: int = 10,
    semirigid_voxel: float = 0.1,
    semirigid_match_distance: float = 0.1,
    smooth_horizontal: float = 0.01,
    smooth_vertical: float = 0.03,
    smooth_yaw_deg: float = 0.3,
    smooth_tilt_deg: float = 3.0,
    normal_neighbours: int = 10,
    min_planarity: float = 0.7,
    robust_kernel: RobustKernel = "cauchy",
    robust_c: float = 1.5,
    min_sigma: float = 0.003,
    ground: bool = True,
    ground_radius: float = 3.0,
    ground_below: float = 0.5,
    floor_height: float | None = None,
    prior_translation: float = 0.05,
    gait_step_hz: float | Literal["auto"] | None = "auto",
    gait_tilt_sigma_deg: float = 30.0,
    gait_height_sigma: float = 0.3,
    tolerance_m: float = 2e-4,
    tolerance_deg: float = 0.005,
    rms_tolerance: float = 0.03,
    solver_tolerance: float = 1e-3,
    workers: int = -1,
    progress: Callable[[int], None] | None = None,
) -> RefineResult:
    """Deform the trajectory in 6 DoF until the cloud agrees with itself.

    points_base: (P, 3) points in base_link (the scanner extrinsic applied); times: (P,) their
    log times; node_of_point: (P,) the slice each point belongs to (index into ``node_times``);
    node_times: (N,) one time per slice, increasing; poses: (N, 4, 4) initial ``T_map_base`` at
    ``node_times``. Distances in metres, times in seconds. ``floor_height`` (map z) overrides
    the estimate of the ground constraint. ``progress`` is advanced once per outer iteration
    (``section_iterations + semirigid_iterations`` in all, fewer when converged early).
    Returns the refined poses at ``node_times`` with per-iteration figures.
    """
    node_times = np.asarray(node_times, np.float64)
    n_nodes = len(node_times)
    if n_nodes < 2:
        raise StageError("refinement needs at least two scanner slices")
    if len(points_base) == 0:
        raise StageError("refinement needs points; the slices are empty")
    if np.any(np.diff(node_times) <= 0):
        raise StageError("slice times are not strictly increasing")
    if not (gait_step_hz is None or gait_step_hz == "auto") and not (
        isinstance(gait_step_hz, (int, float)) and gait_step_hz > 0
    ):
        raise StageError(
            f"the gait's step frequency must be positive, auto or None, not {gait_step_hz!r}"
        )
    node_of_point = np.asarray(node_of_point, np.int64)
    centre = poses[:, :3, 3].mean(axis=0)
    R0 = poses[:, :3, :3].copy()
    t0 = poses[:, :3, 3] - centre
    # the unknowns: a correction C_i = (R, t) per slice, T_i = C_i · T0_i (identity at start)
    R = np.repeat(np.eye(3)[None], n_nodes, axis=0)
    t = np.zeros((n_nodes, 3))
    dt_nodes = np.diff(node_times)
    tilt, yaw = np.radians(smooth_tilt_deg), np.radians(smooth_yaw_deg)
    smooth = np.array([smooth_horizontal, smooth_horizontal, smooth_vertical, tilt, tilt, yaw])

    # --- points: subsample per section and voxel (each pass keeps its own sample)
    world = interpolate_points(node_times, R0, t0, times, points_base)
    section_group = node_of_point // max(section_every, 1)
    sel_sec = (
        voxel_subsample(world, section_group, section_voxel)
        if section_iterations > 0
        else np.zeros(0, np.int64)
    )
    sel_sr = voxel_subsample(world, node_of_point, semirigid_voxel)
    gauge: tuple[int, ...] = (0, 1, 2, 3, 4, 5)

    def subset(sel: I64) -> tuple[F64, F64, I64, F64]:
        """Points of ``sel`` in the map by the initial trajectory, times, slices, rig origins."""
        tp = times[sel]
        rig = interpolate_points(node_times, R0, t0, tp, np.zeros((len(sel), 3)))
        return world[sel], tp, node_of_point[sel], rig

    q_sec, tm_sec, nd_sec, rig_sec = subset(sel_sec)
    q_sr, tm_sr, nd_sr, rig_sr = subset(sel_sr)
    del world

    def place(q: F64, nodes: I64) -> F64:
        """Current map positions: each point moved by its own slice's correction."""
        return np.einsum("nij,nj->ni", R[nodes], q) + t[nodes]

    # semi-rigid points move with the corrections of the two slices around their own time
    lo_sr, alpha_sr = node_interval(node_times, tm_sr)
    lo_sr = lo_sr.astype(np.int64)

    def place_blended(q: F64) -> F64:
        """Current map positions of semi-rigid points: the blend of the two corrections."""
        a = np.einsum("nij,nj->ni", R[lo_sr], q) + t[lo_sr]
        b = np.einsum("nij,nj->ni", R[lo_sr + 1], q) + t[lo_sr + 1]
        return a + alpha_sr[:, None] * (b - a)

    floor_z: float | None = None
    if ground:
        if floor_height is not None:
            floor_z = float(floor_height) - float(centre[2])
        else:
            cand = floor_candidates(q_sr, rig_sr, radius=ground_radius, below=ground_below)
            floor_z = estimate_floor_height(q_sr[cand])
            if floor_z is None:
                logger.warning("no floor found below the rig; ground constraint off")
        if floor_z is not None:
            gauge = (0, 1, 5)  # the floor levels the cloud; z is held by the position prior
    ground_sec = floor_z is not None
    step_hz = (
        estimate_step_frequency(node_times, R0, t0) if gait_step_hz == "auto" else gait_step_hz
    )
    gait = (
        None
        if step_hz is None
        else GaitPrior.build(
            node_times,
            R0,
            t0,
            step_hz,
            sigma_tilt=np.radians(gait_tilt_sigma_deg),
            sigma_height=gait_height_sigma,
        )
    )
    logger.info(
        "refine: %d slices, %d points (%d for sections, %d semi-rigid), floor %s, gait %s",
        n_nodes,
        len(points_base),
        len(sel_sec),
        len(sel_sr),
        "off" if floor_z is None else f"{floor_z + centre[2]:.3f} m",
        "off" if step_hz is None else f"{step_hz:.2f} steps/s",
    )

    reps = section_representatives(n_nodes, section_every)
    sec_of_point = nearest_section(nd_sec, reps)
    rig_sec_idx = np.arange(len(q_sec))
    history: list[IterationStats] = []

    def record(stats: IterationStats) -> None:
        """Keep an outer iteration's figures, log them and advance the progress bar."""
        history.append(stats)
        logger.debug("refine %s", stats)
        if progress is not None:
            progress(1)

    converged = False

    # --- step 1: globally consistent scan matching over sections (LUM)
    for it in range(section_iterations):
        clock = time.perf_counter()
        world = place(q_sec, nd_sec)
        ia, ib, dist = closest_pairs(
            world,
            tm_sec,
            max_distance=match_distance,
            min_separation=min_separation,
            workers=workers,
        )
        scale = robust_scale(dist, floor=min_sigma)
        w = robust_weights(dist, scale, robust_kernel, robust_c)
        links, _sigma = lum_links(
            sec_of_point[ia],
            sec_of_point[ib],
            world[ia],
            world[ib],
            w,
            min_pairs=section_min_pairs,
            min_sigma=min_sigma,
        )
        eq = NormalEquations(len(reps) + (1 if floor_z is not None else 0))
        eq.add_links(links.lo, links.hi, links.info, links.grad)
        n_ground = 0
        if ground_sec and floor_z is not None:
            rig = place(rig_sec, nd_sec)
            cand = floor_candidates(world, rig, radius=ground_radius, below=ground_below)
            cand &= np.abs(world[:, 2] - floor_z) < match_distance
            g = rig_sec_idx[cand]
            if len(g) > 100:
                rz = world[g, 2] - floor_z
                gs = robust_scale(rz, floor=min_sigma)
                gw = robust_weights(rz, gs, robust_kernel, robust_c) / gs**2
                counts = np.bincount(sec_of_point[g], minlength=len(reps))
                ok = counts[sec_of_point[g]] >= min(section_min_pairs, 50)
                n_ground = int(ok.sum())
                _ground_terms(eq, Blend(sec_of_point[g][ok]), world[g][ok], floor_z, gw[ok])
        _chain(
            eq,
            R[reps],
            t[reps],
            t0[reps][:-1],
            np.diff(node_times[reps]),
            smooth,
        )
        if prior_translation > 0:
            _position_prior(eq, R[reps], t[reps], t0[reps], prior_translation)
        _gauge(eq, gauge)
        xi_sec = eq.solve(rtol=solver_tolerance)
        if floor_z is not None:
            floor_z += float(xi_sec[-1, 2]) if floor_height is None else 0.0
            xi_sec = xi_sec[: len(reps)]
        xi = spread_section_twists(xi_sec, reps, n_nodes)
        R, t = apply_twists(R, t, xi)
        stats = IterationStats.measure(
            "sections",
            it,
            links=len(links.lo),
            pairs=len(ia),
            ground_pairs=n_ground,
            residuals=dist,
            robust_scale_m=scale,
            weights=w,
            twists=xi_sec,
            started=clock,
        )
        record(stats)
        if stats.max_step_m < tolerance_m and stats.max_step_deg < tolerance_deg:
            break

    # --- step 2: semi-rigid optimisation over every slice pose
    # a pair's target must lie on a flat patch of its own pass (neighbourhoods fixed at the
    # start: inside a time block the refinement moves points almost rigidly; their flatness
    # is re-evaluated, as the gait's deformation of a block is taken out)
    around = neighbourhoods(
        place_blended(q_sr),
        time_blocks(tm_sr, min_separation),
        neighbours=normal_neighbours,
        workers=workers,
    )
    previous_rms: float | None = None
    for it in range(semirigid_iterations):
        clock = time.perf_counter()
        world = place_blended(q_sr)
        ia, ib, _ = closest_pairs(
            world,
            tm_sr,
            max_distance=semirigid_match_distance,
            min_separation=min_separation,
            workers=workers,
        )
        g = np.zeros(0, np.int64)
        if floor_z is not None:
            rig = place_blended(rig_sr)
            cand = floor_candidates(world, rig, radius=ground_radius, below=ground_below)
            cand &= np.abs(world[:, 2] - floor_z) < semirigid_match_distance
            g = np.flatnonzero(cand)
        # normals and flatness of the points that need them: pair targets, floor candidates
        wanted = np.zeros(len(world), bool)
        wanted[ib] = True
        wanted[g] = True
        need = np.flatnonzero(wanted)
        normals = np.zeros_like(world)
        flat = np.zeros(len(world), bool)
        normals[need], planarity = estimate_normals(world, around[need])
        flat[need] = planarity >= min_planarity
        ia, ib = ia[flat[ib]], ib[flat[ib]]
        g = g[flat[g] & (np.abs(normals[g, 2]) > 0.9)]
        nb = normals[ib]
        r0 = np.einsum("ij,ij->i", nb, world[ia] - world[ib])
        scale = robust_scale(r0, floor=min_sigma)
        rw = robust_weights(r0, scale, robust_kernel, robust_c)
        J = point_jacobians(nb, 0.5 * (world[ia] + world[ib]))
        eq = NormalEquations(n_nodes + (1 if floor_z is not None else 0), chain=n_nodes)
        eq.add_blended_terms(
            Blend(lo_sr[ia], alpha_sr[ia]), Blend(lo_sr[ib], alpha_sr[ib]), J, r0, rw / scale**2
        )
        n_links = _count_links(nd_sr[ia], nd_sr[ib], n_nodes)
        n_ground = len(g)
        if floor_z is not None and n_ground > 100:
            rz = world[g, 2] - floor_z
            gw = robust_weights(rz, scale, robust_kernel, robust_c) / scale**2
            _ground_terms(eq, Blend(lo_sr[g], alpha_sr[g]), world[g], floor_z, gw)
        _chain(eq, R, t, t0[:-1], dt_nodes, smooth)
        if gait is not None:
            gait.add_terms(eq, R, t)
        if prior_translation > 0:
            _position_prior(eq, R, t, t0, prior_translation)
        _gauge(eq, gauge)
        xi = eq.solve(rtol=solver_tolerance)
        if floor_z is not None:
            floor_z += float(xi[-1, 2]) if floor_height is None else 0.0
            xi = xi[:n_nodes]
        R, t = apply_twists(R, t, xi)
        stats = IterationStats.measure(
            "semirigid",
            it,
            links=n_links,
            pairs=len(ia),
            ground_pairs=n_ground,
            residuals=r0,
            robust_scale_m=scale,
            weights=rw,
            twists=xi,
            started=clock,
        )
        record(stats)
        rms = stats.rms_m
        small_step = stats.max_step_m < tolerance_m and stats.max_step_deg < tolerance_deg
        # converged: the steps are negligible, or the last one barely lowered the residuals
        if small_step or (previous_rms is not None and rms > (1.0 - rms_tolerance) * previous_rms):
            converged = True
            break
        previous_rms = rms

    out = np.zeros((n_nodes, 4, 4))
    out[:, :3, :3] = np.einsum("nij,njk->nik", R, R0)
    out[:, :3, 3] = np.einsum("nij,nj->ni", R, t0) + t + centre
    out[:, 3, 3] = 1.0
    return RefineResult(
        node_times=node_times,
        poses=out,
        iterations=history,
        floor_height=None if floor_z is None else floor_z + float(centre[2]),
        points_sections=len(sel_sec),
        points_semirigid=len(sel_sr),
        converged=converged,
        gait_step_hz=step_hz,
    )
