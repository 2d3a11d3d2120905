"""Coarse before fine: rigid sections of the walk registered against each other, one pose graph.

Paper 002 §4.3 first splits the trajectory into sections and matches them by globally consistent
scan matching; the semi-rigid step then starts from the corrected poses. Here:

- a *section* is a few seconds of slices placed by the current trajectory, expressed in the
  frame of its representative slice (its x, y and heading);
- *candidate links* (`candidate_links`): the next sections along the walk, and *revisits* — any
  two sections whose rigs lie within a radius that grows with the distance walked between them
  (the drift the input may have gathered, as slam2d's loop search); a candidate whose clouds
  cannot overlap enough (no cell of one near enough of the other's) is not registered;
- each candidate is registered by point-to-plane ICP with a wide association that shrinks
  level by level (from 3σ of the guess, at most ``coarse_match_start``, halved down to
  ``coarse_match_end``), and kept when enough of its points found a partner at the last level
  (``coarse_min_overlap``); candidates are registered on every core (threads);
- the kept links, with their point-to-plane information (which directions the surfaces pinned:
  along a bare corridor only across and the heading), and the input trajectory's own relative
  motion between consecutive sections (σ growing with the distance walked) form a pose graph
  over the sections' x, y and heading, solved robustly by Levenberg–Marquardt with analytic
  SE(2) Jacobians and a sparse direct solve;
- *rounds*: a section is rigid only as far as the input's error is constant across its
  seconds; each round rebuilds the sections from the last round's poses, so the bend that a
  fast-growing error leaves in them shrinks with the error;
- *the ground plane holds*: the coarse step moves the trajectory in x, y and heading only, never
  in height, roll or pitch, so correcting a stretch cannot tilt the floor (the semi-rigid step
  then adds the per-slice 6-DoF motion against the floor plane).

The correction of every slice is blended linearly between its two section representatives.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix, diags
from scipy.sparse.linalg import spsolve
from scipy.spatial import cKDTree

from lasermap_cli.semirigid.pairs import estimate_normals, neighbourhoods
from lasermap_cli.semirigid.params import RefineParams
from lasermap_cli.semirigid.robust import robust_scale, robust_weights
from lasermap_cli.semirigid.sections import section_representatives_by_time, voxel_subsample

__all__ = [
    "CoarseResult",
    "SectionLinks",
    "candidate_links",
    "coarse_register",
    "register_sections",
]

logger = logging.getLogger(__name__)

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]
_AXES = ("along", "across", "yaw")


@dataclass(frozen=True)
class SectionLinks:
    """Candidate links between sections ``lo < hi`` and whether each is a revisit (``loop``: not
    one of the next sections along the walk)."""

    lo: I64
    hi: I64
    loop: NDArray[np.bool_]

    def __len__(self) -> int:
        return len(self.lo)


def candidate_links(
    centres: F64, walked: F64, *, radius: float, growth: float, neighbours: int = 2
) -> SectionLinks:
    """Section pairs that may overlap: the ``neighbours`` next sections along the walk, and
    revisits: any two whose rig positions ``centres`` (S, 2+) lie within ``radius + growth · w``
    of each other horizontally while the walk between them, ``w`` long (``walked`` (S,): the
    path length at each section, m), is longer than their distance by more than ``radius``."""
    n = len(centres)
    lo, hi = np.triu_indices(n, k=1)
    lo, hi = lo.astype(np.int64), hi.astype(np.int64)
    between = np.abs(walked[hi] - walked[lo])
    apart = np.linalg.norm(centres[hi, :2] - centres[lo, :2], axis=1)
    along = hi - lo <= neighbours
    # a revisit: close now, but the walk between them went away and came back (its length
    # exceeds the straight line by more than the radius)
    revisit = (apart <= radius + growth * between) & (between > apart + radius)
    near = along | revisit
    return SectionLinks(lo[near], hi[near], ~along[near])


# --- SE(2) helpers: a pose is (x, y, θ)
def _compose(a: F64, b: F64) -> F64:
    """``a ∘ b`` for (…, 3) poses."""
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    return np.stack([x, y, a[..., 2] + b[..., 2]], axis=-1)


def _between(a: F64, b: F64) -> F64:
    """``a⁻¹ ∘ b`` for (…, 3) poses (the angle wrapped to (−π, π])."""
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    dth = np.angle(np.exp(1j * (b[..., 2] - a[..., 2])))
    return np.stack([c * dx + s * dy, -s * dx + c * dy, dth], axis=-1)


def _planar(T: F64) -> F64:
    """The x, y and heading of 4 × 4 transforms (…, 4, 4)."""
    return np.stack([T[..., 0, 3], T[..., 1, 3], np.arctan2(T[..., 1, 0], T[..., 0, 0])], axis=-1)


@dataclass(frozen=True)
class Edge:
    """A measured relative pose ``z`` = a⁻¹ ∘ b of sections ``a``, ``b`` with its information
    (3 × 3, in b's frame); ``loop``/``odometry`` tell its kind; ``overlap`` the share of b's
    points with a partner in a at the last level, ``pairs`` how many."""

    a: int
    b: int
    z: F64
    info: F64
    odometry: bool = False
    loop: bool = False
    overlap: float = 0.0
    pairs: int = 0


class _Section:
    """One section's points in its own frame, voxelled, with normals and flatness, per voxel."""

    def __init__(self, local: F64, params: RefineParams) -> None:
        self.local = local
        self.params = params
        self._levels: dict[float, tuple[F64, F64, cKDTree]] = {}

    def level(self, voxel: float) -> tuple[F64, F64, cKDTree]:
        """The points at ``voxel`` on flat, non-horizontal patches (the surfaces that pin x, y
        and heading), their normals and a k-d tree of them."""
        if voxel not in self._levels:
            p = self.params
            keep = voxel_subsample(self.local, np.zeros(len(self.local), np.int64), voxel)
            pts = self.local[keep]
            nb = neighbourhoods(
                pts, np.zeros(len(pts), np.int64), neighbours=_NEIGHBOURS, workers=1
            )
            normals, planarity = estimate_normals(pts, nb)
            ok = (planarity >= p.min_planarity) & (np.abs(normals[:, 2]) < _MAX_NORMAL_Z)
            pts, normals = pts[ok], normals[ok].astype(np.float64)
            self._levels[voxel] = (pts, normals, cKDTree(pts))
        return self._levels[voxel]

    def sources(self, voxel: float) -> tuple[F64, F64, cKDTree]:
        """At most ``_SOURCES`` of the points at ``voxel`` (a seeded draw), to search partners."""
        pts, normals, tree = self.level(voxel)
        if len(pts) <= _SOURCES:
            return pts, normals, tree
        pick = np.sort(np.random.default_rng(0).choice(len(pts), _SOURCES, replace=False))
        return pts[pick], normals[pick], tree


_SOURCES = 3000  # points of a section that search partners in another, per level
_NEIGHBOURS = 20  # of a normal: scan lines farther apart than a voxel need a wide patch
_MAX_NORMAL_Z = np.sin(np.radians(60.0))  # surfaces steeper than 30° from horizontal
_NORMAL_AGREEMENT = np.cos(np.radians(30.0))  # partners' normals within 30° of each other
_ICP_STEPS = 15  # Gauss–Newton steps per association level at most


def _gates(params: RefineParams, sigma: float) -> list[float]:
    """The association distances: from three times the initial guess's σ (``sigma``, m; at
    most ``coarse_match_start``) halved down to ``coarse_match_end`` (both included)."""
    end = params.coarse_match_end
    gates = [min(max(3.0 * sigma, end), params.coarse_match_start)]
    while gates[-1] > end * 1.0001:
        gates.append(max(0.5 * gates[-1], end))
    return gates


def _pairs(
    target: tuple[F64, F64, cKDTree], source: tuple[F64, F64, cKDTree], pose: F64, gate: float
) -> tuple[F64, F64, F64, I64]:
    """Source points placed by ``pose`` (x, y, θ) paired with their nearest target point within
    ``gate`` whose normal agrees: (source points, target normals in the source frame, point-to-
    plane residuals, source indices)."""
    q, nq, tree = target
    p, n_p, _ = source
    c, s = np.cos(pose[2]), np.sin(pose[2])
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    moved = p @ R.T + np.array([pose[0], pose[1], 0.0])
    dist, idx = tree.query(moved, distance_upper_bound=gate, workers=1)
    hit = np.flatnonzero(np.isfinite(dist))
    hit = hit[np.abs(np.einsum("ij,ij->i", n_p[hit] @ R.T, nq[idx[hit]])) >= _NORMAL_AGREEMENT]
    n = nq[idx[hit]]
    r = np.einsum("ij,ij->i", n, moved[hit] - q[idx[hit]])
    return p[hit], n @ R, r, hit


_MIN_SHARE = 0.02  # a direction is pinned when this share of the pairs (weighted) faces it


def _constrained(info: F64, grad: F64, total_weight: float, arm: float) -> tuple[F64, F64]:
    """The pairs' information and gradient with the directions they leave free removed.

    In units where a turn counts as its displacement at the pairs' typical range ``arm``, an
    eigenvalue of the information is the weighted count of pairs whose normals face that
    direction; below ``_MIN_SHARE`` of all (``total_weight``) the pairs do not pin it (a bare
    corridor along itself: its few pairs on a blurred door frame would let the registration
    slide), and it is left to the prior (Zhang et al. 2016's degeneracy-aware solution)."""
    D = np.array([1.0, 1.0, max(arm, 1e-3)])
    scaled = info / np.outer(D, D)
    val, vec = np.linalg.eigh(0.5 * (scaled + scaled.T))
    keep = val >= _MIN_SHARE * total_weight
    V = vec[:, keep]
    proj = V @ V.T
    info_c = np.outer(D, D) * ((V * val[keep]) @ V.T)
    grad_c = D * (proj @ (grad / D))
    return info_c, grad_c


def _register_pair(
    target: _Section, source: _Section, init: F64, prior: F64, params: RefineParams
) -> tuple[F64, F64, float, int]:
    """Point-to-plane ICP in x, y and heading of ``source`` onto ``target`` from ``init``
    (x, y, θ: source frame → target frame), the association shrinking level by level, robust
    weights, and a prior (information ``prior`` 3 × 3) holding the pose near ``init``: the
    input's own uncertainty, so that a direction the surfaces leave free (along a bare
    corridor, in a cloud still blurred by the gait) stays where the input put it. Returns the
    pose, the information of the pairs alone (3 × 3, of the source frame's x, y, heading), the
    share of the source's points paired at the last level and how many."""
    p = params
    pose = init.copy()
    info = np.zeros((3, 3))
    n_pairs, share, arm = 0, 0.0, 1.0
    # the initial guess's σ: its position's, and its heading's at the cloud's typical range
    cov = np.linalg.inv(prior)
    reach = float(np.sqrt(np.mean(np.sum(source.local[:, :2] ** 2, axis=1))))
    sigma = float(np.sqrt(max(cov[0, 0], cov[1, 1]) + cov[2, 2] * reach**2))
    for gate in _gates(p, sigma):
        voxel = max(p.coarse_voxel, 0.25 * gate)
        tgt, src = target.level(voxel), source.sources(voxel)
        for _ in range(_ICP_STEPS):
            ps, nl, r, _ = _pairs(tgt, src, pose, gate)
            if len(r) < 10:  # too few at this level: try the next
                info, n_pairs, share = np.zeros((3, 3)), 0, 0.0
                break
            scale = robust_scale(r, floor=p.min_sigma)
            w = robust_weights(r, scale, p.robust_kernel, p.robust_c) / scale**2
            # d r / d (x, y, θ) of the source frame (right perturbation): n·(e_x, e_y, ẑ × p)
            J = np.column_stack([nl[:, 0], nl[:, 1], nl[:, 1] * ps[:, 0] - nl[:, 0] * ps[:, 1]])
            arm = float(np.sqrt(np.mean(np.sum(ps[:, :2] ** 2, axis=1))))
            info, g = _constrained((J * w[:, None]).T @ J, (J * w[:, None]).T @ r, w.sum(), arm)
            off = _between(init, pose)
            delta: F64 = -np.linalg.solve(info + prior, g + prior @ off).astype(np.float64)
            pose = _compose(pose, delta)
            n_pairs, share = len(r), len(r) / max(len(src[0]), 1)
            if np.hypot(delta[0], delta[1]) + abs(delta[2]) * arm < 0.01 * gate:
                break
    return pose, info, share, n_pairs


def _odometry_information(walked: float, p: RefineParams) -> F64:
    """The information (3 × 3) of the input's relative motion over ``walked`` metres: its σ
    grow as √walked (``coarse_odometry_sigma``, ``coarse_odometry_sigma_deg``)."""
    root = np.sqrt(max(walked, 0.1))
    sig = np.array(
        [p.coarse_odometry_sigma, p.coarse_odometry_sigma, np.radians(p.coarse_odometry_sigma_deg)]
    )
    return np.diag(1.0 / (sig * root) ** 2)


def _odometry_edge(a: int, b: int, pa: F64, pb: F64, walked: float, p: RefineParams) -> Edge:
    """The input trajectory's own relative motion from section a to b."""
    return Edge(a, b, _between(pa, pb), _odometry_information(walked, p), odometry=True)


def _sqrt_info(info: F64) -> F64:
    """An upper factor ``L`` with ``LᵀL = info`` (eigen-decomposition, PSD safe)."""
    val, vec = np.linalg.eigh(0.5 * (info + info.T))
    return (vec * np.sqrt(np.maximum(val, 0.0))).T


def _edge_errors(poses: F64, a: I64, b: I64, z: F64) -> tuple[F64, F64, F64]:
    """Each edge's error ``z⁻¹ ∘ a⁻¹ ∘ b`` (E, 3) and its Jacobians (E, 3, 3) with respect to
    pose a's and pose b's (x, y, θ)."""
    pa, pb = poses[a], poses[b]
    err = _between(z, _between(pa, pb))
    ca, sa = np.cos(pa[:, 2]), np.sin(pa[:, 2])
    cz, sz = np.cos(z[:, 2]), np.sin(z[:, 2])
    # err_t = R_zᵀ R_aᵀ (t_b − t_a): R_zᵀR_aᵀ is the rotation by −(θ_z + θ_a)
    c, s = np.cos(z[:, 2] + pa[:, 2]), np.sin(z[:, 2] + pa[:, 2])
    Rt = np.zeros((len(a), 2, 2))
    Rt[:, 0, 0], Rt[:, 0, 1], Rt[:, 1, 0], Rt[:, 1, 1] = c, s, -s, c
    dt = pb[:, :2] - pa[:, :2]
    # d(R_aᵀ dt)/dθ_a, then rotated by R_zᵀ
    dRa = np.column_stack([-sa * dt[:, 0] + ca * dt[:, 1], -ca * dt[:, 0] - sa * dt[:, 1]])
    dth = np.column_stack([cz * dRa[:, 0] + sz * dRa[:, 1], -sz * dRa[:, 0] + cz * dRa[:, 1]])
    Ja = np.zeros((len(a), 3, 3))
    Jb = np.zeros((len(a), 3, 3))
    Ja[:, :2, :2], Ja[:, :2, 2], Ja[:, 2, 2] = -Rt, dth, -1.0
    Jb[:, :2, :2], Jb[:, 2, 2] = Rt, 1.0
    return err, Ja, Jb


def _solve_weighted(poses: F64, a: I64, b: I64, z: F64, L: F64, *, iterations: int = 50) -> F64:
    """The poses minimising Σ ‖L_e (z_e⁻¹ ∘ a⁻¹ ∘ b)‖², the first held: Levenberg–Marquardt
    with the analytic SE(2) Jacobians and a sparse direct solve of the normal equations."""
    n = len(poses)
    if n < 2:
        return poses.copy()
    rows = np.arange(3 * len(a)).reshape(-1, 3)
    cols_a = 3 * a[:, None] + np.arange(3)
    cols_b = 3 * b[:, None] + np.arange(3)
    current = poses.copy()

    def cost(q: F64) -> float:
        err = _between(z, _between(q[a], q[b]))
        r = np.einsum("eij,ej->ei", L, err)
        return float(np.sum(r * r))

    lam, value = 1e-6, cost(current)
    for _ in range(iterations):
        err, Ja, Jb = _edge_errors(current, a, b, z)
        r = np.einsum("eij,ej->ei", L, err).ravel()
        LJa, LJb = np.einsum("eij,ejk->eik", L, Ja), np.einsum("eij,ejk->eik", L, Jb)
        data = np.concatenate([LJa.ravel(), LJb.ravel()])
        rr = np.concatenate([np.repeat(rows, 3, axis=1).ravel()] * 2)
        cc = np.concatenate([np.tile(cols_a, 3).ravel(), np.tile(cols_b, 3).ravel()])
        J = csr_matrix((data, (rr, cc)), shape=(len(r), 3 * n))[:, 3:]  # the first held
        H = (J.T @ J).tocsc()
        g = J.T @ r
        diag = H.diagonal()
        while True:
            step = spsolve(H + diags(lam * np.maximum(diag, 1e-12)), -g)
            trial = current.copy()
            trial[1:] += step.reshape(-1, 3)
            new = cost(trial)
            if new <= value or lam > 1e8:
                break
            lam *= 10.0
        if new > value:
            break
        current, improvement, value = trial, value - new, new
        lam = max(lam * 0.1, 1e-9)
        if improvement <= 1e-12 * max(value, 1e-300) or np.abs(step).max() < 1e-9:
            break
    return current


_CHI2_3_MEDIAN = 2.366  # the median of a χ² with 3 degrees of freedom


def solve_pose_graph(
    poses: F64, edges: list[Edge], *, robust_c: float = 1.5, iterations: int = 6
) -> tuple[F64, F64]:
    """The section poses (S, 3) minimising Σ ρ(‖L_e (z_e⁻¹ ∘ a⁻¹ ∘ b)‖) over ``edges`` (LᵀL their
    information), the first pose held (the gauge); ``poses`` is the start.

    The registration edges' information is rescaled by a variance factor (their median χ² over a
    χ²₃'s: point-to-plane pairs are not independent, so their information overstates), and a
    Cauchy kernel of ``robust_c`` (in those σ) down-weights links that disagree with the rest —
    a registration caught in a wrong minimum. Odometry edges keep their own σ. Returns the
    poses and each edge's final weight."""
    n = len(poses)
    weights = np.ones(len(edges))
    if n < 2 or not edges:
        return poses.copy(), weights
    a = np.array([e.a for e in edges])
    b = np.array([e.b for e in edges])
    z = np.array([e.z for e in edges])
    L = np.array([_sqrt_info(e.info) for e in edges])
    odo = np.array([e.odometry for e in edges])
    factor = 1.0
    current = poses.copy()
    for it in range(iterations):
        scale = np.where(odo, 1.0, 1.0 / np.sqrt(factor))
        current = _solve_weighted(current, a, b, z, L * (np.sqrt(weights) * scale)[:, None, None])
        err = _between(z, _between(current[a], current[b]))
        chi2 = np.einsum("eij,ej->ei", L, err)
        chi2 = np.einsum("ei,ei->e", chi2, chi2)
        if not np.any(~odo):
            break
        # the variance factor from the registration edges, robustly (their median χ²)
        factor = max(float(np.median(chi2[~odo])) / _CHI2_3_MEDIAN, 1.0)
        m2 = chi2 / np.where(odo, 1.0, factor)
        weights = (
            np.where(odo, 1.0, 1.0 / (1.0 + m2 / robust_c**2)) if it < iterations - 1 else weights
        )
    return current, weights


@dataclass(frozen=True)
class CoarseResult:
    """The coarse step's corrected poses (N, 4, 4) and its section graph.

    Per section (S): the representative slice's ``times``, ``moved_m``/``turned_deg`` how far the
    step moved and turned it, ``sigma`` (S, 3) the σ of its position along its heading, across
    it (m) and of its heading (deg) from its registration links alone (inf: unlinked); per link
    (L): ``links`` (a, b), ``loop``, ``overlap`` and ``pairs``."""

    poses: F64
    times: F64
    moved_m: F64
    turned_deg: F64
    sigma: F64
    links: I64
    loop: NDArray[np.bool_]
    overlap: F64
    pairs: I64
    candidates: int
    wall_s: float

    def weak(self, ratio: float = 10.0) -> list[list[str]]:
        """Per section the directions its links pinned little: a position σ infinite or more
        than ``ratio`` times its better one (along a bare corridor: ``along``), a heading σ
        infinite (every direction of an unlinked section)."""
        out: list[list[str]] = []
        for s in self.sigma:
            best = min(s[0], s[1])
            weak = [a for a, v in zip(_AXES[:2], s[:2], strict=True) if not v <= ratio * best]
            out.append(weak + (["yaw"] if not np.isfinite(s[2]) else []))
        return out

    def as_dict(self) -> dict[str, Any]:
        """The figures for report.json (rounded; inf as None)."""

        def r(v: float, k: int) -> float | None:
            return round(float(v), k) if np.isfinite(v) else None

        weak = self.weak()
        return {
            "sections": [
                {
                    "time": r(t, 3),
                    "moved_m": r(m, 4),
                    "turned_deg": r(d, 4),
                    "sigma": {
                        "along_m": r(s[0], 5),
                        "across_m": r(s[1], 5),
                        "yaw_deg": r(s[2], 5),
                    },
                    "weak": w,
                }
                for t, m, d, s, w in zip(
                    self.times, self.moved_m, self.turned_deg, self.sigma, weak, strict=True
                )
            ],
            "links": [
                {"a": int(a), "b": int(b), "loop": bool(lp), "overlap": r(o, 3), "pairs": int(n)}
                for (a, b), lp, o, n in zip(
                    self.links, self.loop, self.overlap, self.pairs, strict=True
                )
            ],
            "candidates": self.candidates,
            "loop_links": int(np.count_nonzero(self.loop)),
            "max_moved_m": r(self.moved_m.max(initial=0.0), 4),
            "max_turned_deg": r(self.turned_deg.max(initial=0.0), 4),
            "wall_s": round(self.wall_s, 2),
        }


def _cell_keys(section: _Section, frame: F64, cell: float, *, dilate: bool) -> I64:
    """The ``cell``-sized map cells (x, y, z) of a section's flat, upright points placed at
    ``frame``, as sorted unique keys; ``dilate`` adds every cell's 26 neighbours."""
    pts = section.level(section.params.coarse_voxel)[0]
    c, s = np.cos(frame[2]), np.sin(frame[2])
    world = np.column_stack(
        [frame[0] + c * pts[:, 0] - s * pts[:, 1], frame[1] + s * pts[:, 0] + c * pts[:, 1]]
    )
    ijk = np.floor(np.column_stack([world, pts[:, 2]]) / cell).astype(np.int64)
    if dilate:
        offsets = np.stack(np.meshgrid(*[np.arange(-1, 2)] * 3, indexing="ij"), -1).reshape(-1, 3)
        ijk = (ijk[:, None, :] + offsets[None]).reshape(-1, 3)
    span = np.int64(1 << 20)
    return np.unique(((ijk[:, 0] + span // 2) * span + (ijk[:, 1] + span // 2)) * span + ijk[:, 2])


def _worth_registering(
    sections: list[_Section], frames: F64, cand: SectionLinks, params: RefineParams
) -> NDArray[np.bool_]:
    """Candidates whose sections can overlap enough: the share of b's cells (of the widest
    association distance) with a cell of a at most one cell away is at least
    ``coarse_min_overlap`` (the share of b's points that must pair at the end; a point that
    pairs lies in such a cell). Registering the others would only reject them, slowly."""
    cell = params.coarse_match_start
    own = [_cell_keys(sec, f, cell, dilate=False) for sec, f in zip(sections, frames, strict=True)]
    near = [_cell_keys(sec, f, cell, dilate=True) for sec, f in zip(sections, frames, strict=True)]
    keep = np.zeros(len(cand), bool)
    for k, (a, b) in enumerate(zip(cand.lo, cand.hi, strict=True)):
        if len(own[b]):
            keep[k] = (
                np.isin(own[b], near[a], assume_unique=True).mean() >= params.coarse_min_overlap
            )
    return keep


def _threads(params: RefineParams) -> int:
    """Registration threads: ``workers`` (−1: every core)."""
    return (os.cpu_count() or 1) if params.workers < 0 else max(int(params.workers), 1)


def register_sections(
    sections: list[_Section], frames: F64, odometry_frames: F64, walked: F64, params: RefineParams
) -> tuple[F64, list[Edge], int]:
    """Register the candidate links of ``sections`` (their frames at ``frames`` (S, 3)) and solve
    the pose graph with the input trajectory's own relative motion (``odometry_frames``, the
    sections' frames as the input placed them). Returns the section poses, the registration
    edges and how many candidates were tried (after the overlap test)."""
    p = params
    cand = candidate_links(
        frames,
        walked,
        radius=p.loop_radius,
        growth=p.loop_radius_growth,
        neighbours=p.coarse_neighbours,
    )
    tried = np.flatnonzero(_worth_registering(sections, frames, cand, p))

    def register(k: int) -> Edge | None:
        a, b = int(cand.lo[k]), int(cand.hi[k])
        init = _between(frames[a], frames[b])
        prior = _odometry_information(abs(walked[b] - walked[a]), p)
        z, info, overlap, pairs = _register_pair(sections[a], sections[b], init, prior, p)
        if overlap < p.coarse_min_overlap or pairs < p.section_min_pairs:
            return None
        return Edge(a, b, z, info, loop=bool(cand.loop[k]), overlap=overlap, pairs=pairs)

    # the k-d tree queries and the normal estimates release the GIL: threads share the cores
    with ThreadPoolExecutor(max_workers=_threads(p)) as pool:
        edges = [e for e in pool.map(register, tried) if e is not None]
    odometry = [
        _odometry_edge(
            s, s + 1, odometry_frames[s], odometry_frames[s + 1], walked[s + 1] - walked[s], p
        )
        for s in range(len(frames) - 1)
    ]
    solved, _ = solve_pose_graph(frames, odometry + edges, robust_c=p.robust_c)
    return solved, edges, len(tried)


def _sigma(n_sections: int, edges: list[Edge]) -> F64:
    """Per section the σ (along, across in m; heading in deg) from its registration links alone
    (the partners held), in the frame of its own heading."""
    info = np.zeros((n_sections, 3, 3))
    for e in edges:
        info[e.b] += e.info
        # seen from a: b = a ∘ z, so a's perturbation δa moves b by Ad(z⁻¹) δa
        c, s = np.cos(e.z[2]), np.sin(e.z[2])
        x, y = e.z[0], e.z[1]
        ad_inv = np.array([[c, s, s * x - c * y], [-s, c, c * x + s * y], [0.0, 0.0, 1.0]])
        info[e.a] += ad_inv.T @ e.info @ ad_inv
    out = np.full((n_sections, 3), np.inf)
    for k in range(n_sections):
        val, vec = np.linalg.eigh(0.5 * (info[k] + info[k].T))
        free = val <= 1e-9 * max(float(val.max()), 1e-300)
        var = (vec[:, ~free] ** 2 / val[~free]).sum(axis=1)
        pinned = ~(np.abs(vec[:, free]) > 1e-6).any(axis=1)  # no free direction moves it
        out[k] = np.where(pinned, np.sqrt(var), np.inf)
        out[k, 2] = np.degrees(out[k, 2])
    return out


def _local_points(points_base: F64, node_of_point: I64, idx: I64, poses: F64, frame: F64) -> F64:
    """Points ``idx`` placed by their slices' ``poses`` and expressed in ``frame`` (x, y,
    heading; heights stay map heights)."""
    nd = node_of_point[idx]
    world = np.einsum("pij,pj->pi", poses[nd, :3, :3], points_base[idx]) + poses[nd, :3, 3]
    c, si = np.cos(frame[2]), np.sin(frame[2])
    dx, dy = world[:, 0] - frame[0], world[:, 1] - frame[1]
    return np.column_stack([c * dx + si * dy, -si * dx + c * dy, world[:, 2]])


def _apply_corrections(
    poses: F64, planar: F64, node_times: F64, reps: I64, frames: F64, solved: F64
) -> F64:
    """``poses`` (N, 4, 4) moved in x, y and heading by the section corrections ``frames`` →
    ``solved`` (S, 3), each slice's blended linearly in time between its two representatives
    (``planar``: the poses' own x, y, unwrapped heading)."""
    n = len(poses)
    k = np.clip(np.searchsorted(reps, np.arange(n), side="right") - 1, 0, max(len(reps) - 2, 0))
    if len(reps) > 1:
        t_lo, t_hi = node_times[reps[k]], node_times[reps[k + 1]]
        alpha = np.clip((node_times - t_lo) / np.maximum(t_hi - t_lo, 1e-9), 0.0, 1.0)
    else:
        k, alpha = np.zeros(n, np.int64), np.zeros(n)
    hi = np.minimum(k + 1, len(reps) - 1)
    # a slice moved with each representative's correction (applied about that representative)
    moved_lo = _compose(solved[k], _between(frames[k], planar))
    moved_hi = _compose(solved[hi], _between(frames[hi], planar))
    dth_lo = np.angle(np.exp(1j * (moved_lo[:, 2] - planar[:, 2])))
    dth_hi = np.angle(np.exp(1j * (moved_hi[:, 2] - planar[:, 2])))
    dyaw = (1.0 - alpha) * dth_lo + alpha * dth_hi
    out = poses.copy()
    cz, sz = np.cos(dyaw), np.sin(dyaw)
    Rz = np.zeros((n, 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = cz, -sz, sz, cz, 1.0
    out[:, :3, :3] = np.einsum("nij,njk->nik", Rz, poses[:, :3, :3])
    out[:, :2, 3] = (1.0 - alpha)[:, None] * moved_lo[:, :2] + alpha[:, None] * moved_hi[:, :2]
    return out


def coarse_register(
    points_base: F64,
    node_of_point: I64,
    node_times: F64,
    poses: F64,
    params: RefineParams,
    *,
    progress: Callable[[int], None] | None = None,
) -> CoarseResult:
    """Register rigid sections of the walk against each other and return the corrected slice
    poses (x, y and heading only: height, roll and pitch stay as given, the floor holds).

    points_base: (P, 3) points in base_link; node_of_point: (P,) their slice; node_times: (N,);
    poses: (N, 4, 4) the input ``T_map_base``. ``progress`` advances once per section built
    (``coarse_rounds`` times per section)."""
    clock = time.perf_counter()
    p = params
    n = len(node_times)
    planar = _planar(poses)
    planar[:, 2] = np.unwrap(planar[:, 2])
    step_xy = np.linalg.norm(np.diff(planar[:, :2], axis=0), axis=1)
    walked_nodes = np.concatenate([[0.0], np.cumsum(step_xy)])
    reps = section_representatives_by_time(node_times, p.coarse_section_s)
    # each slice belongs to the section whose representative is nearest in time
    bounds = 0.5 * (node_times[reps[:-1]] + node_times[reps[1:]])
    section_of_node = np.searchsorted(bounds, node_times).astype(np.int64)
    order = np.argsort(node_of_point, kind="stable")
    starts = np.searchsorted(node_of_point[order], np.arange(n + 1))
    members = [np.flatnonzero(section_of_node == s) for s in range(len(reps))]
    spans = [order[starts[m[0]] : starts[m[-1] + 1]] for m in members]
    frames_in = planar[reps]
    current, current_planar = poses, planar
    edges: list[Edge] = []
    n_candidates = 0
    # a section is rigid only as far as the input's error is constant across it: an error that
    # changes within a section's seconds (a heading error that does not bend the path, most)
    # bends its cloud and biases its links; each round rebuilds the sections from the last
    # round's poses, so the bend shrinks with the error that is left
    for _ in range(max(p.coarse_rounds, 1)):
        frames = current_planar[reps]
        sections = [
            _Section(_local_points(points_base, node_of_point, idx, current, frames[s]), p)
            for s, idx in enumerate(spans)
        ]
        if progress is not None:
            progress(len(sections))
        solved, edges, n_candidates = register_sections(
            sections, frames, frames_in, walked_nodes[reps], p
        )
        current = _apply_corrections(current, current_planar, node_times, reps, frames, solved)
        current_planar = _planar(current)
        current_planar[:, 2] = np.unwrap(current_planar[:, 2])
    solved = current_planar[reps]
    moved = np.linalg.norm(solved[:, :2] - frames_in[:, :2], axis=1)
    turned = np.degrees(np.abs(np.angle(np.exp(1j * (solved[:, 2] - frames_in[:, 2])))))
    links = np.array([[e.a, e.b] for e in edges], np.int64).reshape(-1, 2)
    result = CoarseResult(
        poses=current,
        times=node_times[reps],
        moved_m=moved,
        turned_deg=turned,
        sigma=_sigma(len(reps), edges),
        links=links,
        loop=np.array([e.loop for e in edges], bool),
        overlap=np.array([e.overlap for e in edges]),
        pairs=np.array([e.pairs for e in edges], np.int64),
        candidates=n_candidates,
        wall_s=time.perf_counter() - clock,
    )
    logger.info(
        "coarse: %d sections, %d of %d candidate links (%d revisits), moved ≤ %.3f m, "
        "turned ≤ %.2f°, %.1f s",
        len(reps),
        len(edges),
        n_candidates,
        int(result.loop.sum()),
        float(moved.max(initial=0.0)),
        float(turned.max(initial=0.0)),
        result.wall_s,
    )
    return result
