"""Point-to-line ICP in 2D against a ray-cast model scan, with degeneracy handling.

Point-to-line (Censi 2008, PL-ICP; Chen & Medioni 1992) rather than point-to-point: the residual
is the distance of a scene point to the tangent line of its model correspondence, so motion
*along* a wall costs nothing and the iteration slides to the minimum in a few steps instead of
the many small ones point-to-point needs in corridors. Normals come from the model scan
(principal axis of ±2 neighbouring model points). Correspondences are projective (the scene
point's polar angle in the model's sensor frame gives the beam, the nearest of the neighbouring
model beams wins), as in KinectFusion, so no search tree is needed.

Degeneracy (long corridors): the constant-velocity prediction enters as a prior,
``cost = Σ ρ(eᵢ)/σ_r² + (x − x_pred)ᵀ Λ_pred (x − x_pred)``, so along a direction the scan does
not observe (the corridor axis: every normal across it) the pose stays at the prediction
instead of drifting on noise, while observed directions follow the data (a one-step
Gauss-Newton/Kalman fusion; cf. Zhang, Kaess & Singh 2016 on degeneracy). Directions of the
normal matrix H = JᵀWJ whose information is below the prior's are counted as degenerate.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["IcpResult", "ModelScan", "icp_point_to_line", "model_scan", "weakest_direction"]

F64 = NDArray[np.float64]

_FAR = 1e10  # coordinate of a missing model point: its squared distance is ≈ 1e20
_FAR_D2 = 1e18
_WINDOW = 2  # the widest association window, beams
_PAD = 2 * _WINDOW + 1  # padding slots before the first beam and after the last
_WEAK_RETURNS = 3.0  # a translation observed by less is weak (`_weak_axis_vote`)
_SEES_AXIS = 0.7  # |normal · weak axis| of a return that sees it (≈ 45°)


@dataclass(frozen=True)
class ModelScan:
    """A (virtual) scan in the map frame: points per beam (NaN where none) and their normals."""

    origin: F64  # (2,) sensor position in the map frame
    yaw: float  # sensor heading, rad
    angle_min: float
    angle_increment: float
    points: F64  # (n, 2), NaN rows where the beam has no model point
    normals: F64  # (n, 2), unit; NaN where unknown
    valid: NDArray[np.bool_]  # beams with a point and a normal

    @property
    def count(self) -> int:
        return int(self.valid.sum())

    @cached_property
    def _padded(self) -> F64:
        """(4, n + 2·``_PAD``): rows x, y of the model points and of their normals, with
        ``_PAD`` slots of padding before the first beam and after the last. Beams without a
        point and normal (and the padding) sit at ``_FAR``: a projective lookup needs no bounds
        check or mask."""
        n = len(self.valid)
        out = np.full((4, n + 2 * _PAD), _FAR)
        inner = slice(_PAD, _PAD + n)
        out[0, inner] = np.where(self.valid, self.points[:, 0], _FAR)
        out[1, inner] = np.where(self.valid, self.points[:, 1], _FAR)
        out[2:, inner] = np.where(self.valid, self.normals.T, 0.0)
        return out

    def _nearest(self, x: F64, y: F64, window: int) -> tuple[NDArray[np.intp], F64]:
        """Padded index of the nearest model point among ±``window`` beams of the projective
        one (a padding slot when none) and the squared distance to it."""
        slot = np.empty(len(x), np.intp)
        d2 = np.empty(len(x))
        _nearest_slots(
            self._padded,
            self._beam_geometry,
            window,
            np.ascontiguousarray(x, np.float64),
            np.ascontiguousarray(y, np.float64),
            slot,
            d2,
        )
        return slot, d2

    @cached_property
    def _beam_geometry(self) -> F64:
        """Sensor x, y, the first beam's heading and 1 / the angle increment, for the kernels."""
        return np.array(
            [self.origin[0], self.origin[1], self.yaw + self.angle_min, 1.0 / self.angle_increment]
        )

    def associate(self, points: F64, window: int = 1) -> tuple[NDArray[np.intp], F64]:
        """Nearest model beam (among ±``window`` beams of the projective one) for each point.

        Returns the beam index (−1 outside the model's overlap) and the Euclidean distance
        (inf outside the overlap).
        """
        if not 0 <= window <= _WINDOW:
            raise ValueError(f"window must be 0…{_WINDOW} beams")
        slot, d2 = self._nearest(points[:, 0], points[:, 1], window)
        found = d2 < _FAR_D2
        return np.where(found, slot - _PAD, -1), np.where(found, np.sqrt(d2), np.inf)

    def distances(self, points: F64, window: int = 1) -> F64:
        """Euclidean distance to the nearest associated model point (inf outside the overlap)."""
        return self.associate(points, window)[1]


@njit(cache=True, nogil=True)
def _nearest_slot(padded: F64, geometry: F64, window: int, x: float, y: float) -> tuple[int, float]:
    """`ModelScan._nearest` for one point: the slot of `ModelScan._padded` holding the nearest
    model point among ±``window`` beams of the projective one, and the squared distance to it.
    ``geometry`` is `ModelScan._beam_geometry`."""
    n = padded.shape[1] - 2 * _PAD
    phi = math.atan2(y - geometry[1], x - geometry[0]) - geometry[2]
    centre = int(np.rint((phi % (2 * math.pi)) * geometry[3]))
    # from beam −window − 1 down and n + window up, every candidate is padding
    centre = min(max(centre, -window - 1), n + window)
    best, best_d2 = -1, math.inf
    for b in range(centre + _PAD - window, centre + _PAD + window + 1):
        dx = x - padded[0, b]
        dy = y - padded[1, b]
        d2 = dx * dx + dy * dy
        if d2 < best_d2:
            best, best_d2 = b, d2
    return best, best_d2


@njit(cache=True, nogil=True)
def _nearest_slots(
    padded: F64,
    geometry: F64,
    window: int,
    x: F64,
    y: F64,
    slot: NDArray[np.intp],
    d2: F64,
) -> None:
    for k in range(len(x)):
        slot[k], d2[k] = _nearest_slot(padded, geometry, window, x[k], y[k])


@njit(cache=True, nogil=True)
def _pca_normal(
    pts: F64, have: NDArray[np.bool_], b: int, origin: F64, max_gap: float
) -> tuple[float, float, bool]:
    """The normal (towards the sensor at ``origin``) of beam ``b`` from the minor principal axis
    of its ±2 neighbouring points (see `model_scan`), and whether they describe a line."""
    n = len(have)
    px, py = pts[b, 0], pts[b, 1]
    cnt = 0
    sx = sy = sxx = syy = sxy = 0.0
    for off in range(-2, 3):
        j = b + off
        if not (0 <= j < n and have[j]):
            continue
        qx = pts[j, 0] - px
        qy = pts[j, 1] - py
        # normals never bridge depth jumps: neighbours within max_gap per beam of offset
        if not math.hypot(qx, qy) <= max_gap * max(abs(off), 1):
            continue
        cnt += 1
        sx += qx
        sy += qy
        sxx += qx * qx
        syy += qy * qy
        sxy += qx * qy
    c = max(cnt, 1)
    mx, my = sx / c, sy / c
    cxx = sxx / c - mx**2
    cyy = syy / c - my**2
    cxy = sxy / c - mx * my
    # direction of the major axis: 0.5·atan2(2cxy, cxx − cyy); the normal is perpendicular
    theta = 0.5 * math.atan2(2 * cxy, cxx - cyy)
    nx, ny = -math.sin(theta), math.cos(theta)
    if nx * (origin[0] - px) + ny * (origin[1] - py) < 0:
        nx, ny = -nx, -ny
    # a line needs ≥ 3 points and a clear direction (major ≫ minor eigenvalue)
    tr = cxx + cyy
    det = cxx * cyy - cxy * cxy
    disc = math.sqrt(max(tr * tr / 4 - det, 0.0))
    return nx, ny, cnt >= 3 and tr / 2 - disc <= 0.1 * max(tr / 2 + disc, 1e-12)


@njit(cache=True, nogil=True)
def _unit_gradients(
    grad: F64,
    known: NDArray[np.bool_],
    beams: NDArray[np.intp],
    min_norm: float,
    normals: F64,
    valid: NDArray[np.bool_],
) -> None:
    """The map's surface normals: the gradients at least ``min_norm`` long, as unit vectors."""
    for k in range(len(beams)):
        norm = math.hypot(grad[k, 0], grad[k, 1])
        if known[k] and norm > min_norm:
            normals[beams[k], 0] = grad[k, 0] / norm
            normals[beams[k], 1] = grad[k, 1] / norm
            valid[beams[k]] = True


@njit(cache=True, nogil=True)
def _complete_model(
    pts: F64,
    have: NDArray[np.bool_],
    rays: F64,
    origin: F64,
    max_gap: float,
    min_incidence_cos: float,
    normals: F64,
    valid: NDArray[np.bool_],
) -> None:
    """The scan's own normals (`_pca_normal`) where the map gave none, the grazing rays left
    out, NaN where there is no point or normal."""
    for b in range(len(have)):
        if have[b] and not valid[b]:
            normals[b, 0], normals[b, 1], valid[b] = _pca_normal(pts, have, b, origin, max_gap)
        # grazing rays: a range error there says almost nothing across the surface but its
        # noisy normal couples it into the along-surface direction (the axis of a corridor)
        if abs(normals[b, 0] * rays[b, 0] + normals[b, 1] * rays[b, 1]) < min_incidence_cos:
            valid[b] = False
        if not have[b]:
            pts[b, 0] = pts[b, 1] = math.nan
        if not valid[b]:
            normals[b, 0] = normals[b, 1] = math.nan


def model_scan(
    origin: F64,
    yaw: float,
    angle_min: float,
    angle_increment: float,
    ranges: F64,
    *,
    max_gap: float = 0.3,
    gradient: Callable[[F64], tuple[F64, NDArray[np.bool_]]] | None = None,
    min_incidence_cos: float = 0.0,
) -> ModelScan:
    """Model points and normals from ray-cast ``ranges`` (NaN = no surface).

    With ``gradient`` (points → gradient of the signed distance, valid mask; e.g.
    `TsdGrid.gradient`) the normal is the map's own surface normal where it is known — far,
    sparsely sampled surfaces (door recesses down a corridor) keep their orientation.
    Elsewhere:

    The normal of beam i is the minor principal axis of the valid points among beams i−2…i+2
    that lie within ``max_gap``·(beam offset) of point i (so normals never bridge depth jumps),
    oriented towards the sensor.
    """
    n = len(ranges)
    origin = np.asarray(origin, np.float64)
    a = yaw + angle_min + angle_increment * np.arange(n)
    rays = np.column_stack([np.cos(a), np.sin(a)])
    pts = origin + ranges[:, None] * rays
    have = np.isfinite(ranges)
    normals = np.zeros((n, 2))
    valid = np.zeros(n, bool)
    if gradient is not None and np.any(have):
        idx = np.flatnonzero(have)
        grad, known = gradient(pts[idx])
        _unit_gradients(grad, known, idx, 0.3, normals, valid)
    _complete_model(pts, have, rays, origin, max_gap, min_incidence_cos, normals, valid)
    return ModelScan(
        origin=np.asarray(origin, np.float64),
        yaw=float(yaw),
        angle_min=angle_min,
        angle_increment=angle_increment,
        points=pts,
        normals=normals,
        valid=valid,
    )


@dataclass(frozen=True)
class IcpResult:
    """Sensor pose (x, y, yaw) in the map frame and the match quality."""

    pose: F64  # (3,)
    inlier_ratio: float  # fraction of overlapping scene points within inlier_distance
    rms: float  # point-to-line RMS of the inliers, metres
    overlap: int  # scene points with a model correspondence
    information: F64  # (3, 3) JᵀJ of the inliers at the solution (x, y, yaw)
    degenerate: int  # directions observed less well than the prediction (corridor axis)
    iterations: int


def _solve3(H: F64, g: F64) -> F64:
    """``H⁻¹ g`` for a symmetric positive-definite 3 × 3 ``H`` by its Cholesky factor, in
    plain floats: at this size the LAPACK call's overhead is most of the cost."""
    (a, b, c), (_, e, f), (_, _, i) = H.tolist()
    x, y, z = g.tolist()
    if a <= 0.0:
        return np.asarray(np.linalg.solve(H, g), np.float64)
    l11 = math.sqrt(a)
    l21, l31 = b / l11, c / l11
    p2 = e - l21 * l21
    if p2 <= 0.0:
        return np.asarray(np.linalg.solve(H, g), np.float64)
    l22 = math.sqrt(p2)
    l32 = (f - l21 * l31) / l22
    p3 = i - l31 * l31 - l32 * l32
    if p3 <= 0.0:  # not positive definite in floating point: LAPACK's pivoted LU
        return np.asarray(np.linalg.solve(H, g), np.float64)
    l33 = math.sqrt(p3)
    # L u = g, then Lᵀ v = u
    u1 = x / l11
    u2 = (y - l21 * u1) / l22
    u3 = (z - l31 * u1 - l32 * u2) / l33
    v3 = u3 / l33
    v2 = (u2 - l32 * v3) / l22
    v1 = (u1 - l21 * v2 - l31 * v3) / l11
    return np.array([v1, v2, v3])


def _count_below(H: F64, level: float) -> int:
    """How many eigenvalues of the symmetric 3 × 3 ``H`` are at most ``level``: the negative
    pivots of ``H − level·I`` (Sylvester's law of inertia; `eigvalsh` when a pivot is zero)."""
    (a, b, c), (_, e, f), (_, _, i) = (H - level * np.eye(3)).tolist()
    m2 = a * e - b * b
    m3 = a * (e * i - f * f) - b * (b * i - c * f) + c * (b * f - c * e)
    if a == 0.0 or m2 == 0.0 or m3 == 0.0:
        return int((np.linalg.eigvalsh(H) <= level).sum())
    return (a < 0) + (m2 / a < 0) + (m3 / m2 < 0)


def weakest_direction(H: F64) -> tuple[float, F64]:
    """Smaller eigenvalue of the symmetric 2 × 2 ``H`` (a translational information block) and
    its unit eigenvector: how well, and along which axis, the least observed translation is
    constrained."""
    (a, b), (_, c) = H[:2, :2].tolist()
    value = (a + c) / 2 - math.hypot((a - c) / 2, b)
    u = np.array([b, value - a]) if abs(b) > 1e-12 else np.array([float(a <= c), float(a > c)])
    return value, u / np.hypot(*u)


def _weak_axis_vote(
    pose: F64, e: F64, J: F64, used: NDArray[np.bool_], *, search: float
) -> F64 | None:
    """A better start along the least observed translation, or None.

    ``e`` and ``J`` are the point-to-line residuals and Jacobians at ``pose`` of the scene points
    within the first gate, ``used`` those within the final gate (the ones ICP ended with). When
    these constrain one translation by less than three returns' worth of information (a
    corridor's axis), the returns whose normals lie within about 45° of that axis vote for a
    shift along it: each for the shifts in ±``search`` (1 cm steps) that bring it within 3 cm
    of its model line (the residual is linear in the shift). The shift with the most votes wins
    when at least 3 returns, and 2 more than for no shift, agree. This recovers the few far
    returns (a corridor's end wall) that the Huber weights and the shrinking gate let go of once
    the prediction had run ahead of them."""
    if len(e) < 3:
        return None
    weakest, u = weakest_direction(J[used, :2].T @ J[used, :2])
    if weakest >= _WEAK_RETURNS:
        return None
    along = J[:, 0] * u[0] + J[:, 1] * u[1]
    see = np.abs(along) >= _SEES_AXIS
    if np.count_nonzero(see) < 3:
        return None
    shifts = np.arange(-round(search / 0.01), round(search / 0.01) + 1) * 0.01
    votes = (np.abs(e[see][None, :] + shifts[:, None] * along[see][None, :]) < 0.03).sum(axis=1)
    best = int(np.argmax(votes))
    if votes[best] < 3 or votes[best] < votes[len(shifts) // 2] + 2:
        return None
    start = pose.copy()
    start[:2] += shifts[best] * u
    return start


def _cos_sin_xy(pose: F64) -> F64:
    """(x, y, yaw) as the kernels take it: (cos yaw, sin yaw, x, y)."""
    return np.array([math.cos(pose[2]), math.sin(pose[2]), pose[0], pose[1]])


@dataclass(frozen=True)
class _Objective:
    """The Huber-weighted point-to-line cost of a scene against a model plus the prior ``P`` at
    the prediction ``pred``."""

    model: ModelScan
    scene: F64  # (2, N): x and y in the sensor frame
    pred: F64
    P: F64
    huber: float

    def step(self, pose: F64, gate: float) -> F64 | None:
        """One Gauss-Newton step over the points within ``gate`` of the model (None when fewer
        than 3). The step is a rotation about the current sensor position plus a translation:
        additive in (x, y, yaw), because the Jacobian's rotation column uses the arm from the
        sensor."""
        H = self.P.copy()
        g = np.zeros(3)
        m = _huber_normal_equations(
            _cos_sin_xy(pose),
            self.scene,
            self.model._padded,
            self.model._beam_geometry,
            gate,
            self.huber,
            H,
            g,
        )
        if m < 3:
            return None
        dp = pose - self.pred
        dp[2] = math.remainder(dp[2], 2 * math.pi)
        return -_solve3(H, g + self.P.diagonal() * dp)

    def refine_at_gate(self, pose: F64, min_distance: float, iterations: int = 3) -> F64 | None:
        """A few steps from ``pose`` with the gate at twice, then at ``min_distance`` (None when
        fewer than 3 points match)."""
        gate = 2 * min_distance
        for _ in range(iterations):
            delta = self.step(pose, gate)
            if delta is None:
                return None
            pose = pose + delta
            gate = min_distance
        return pose

    def at(self, pose: F64, gate: float) -> tuple[int, F64, F64, F64]:
        """At ``pose``: the overlap (points with a model correspondence) and, of the points
        within ``gate`` of the model, their distances, point-to-line residuals and Jacobians."""
        size = self.scene.shape[1]
        dist, e, J = np.empty(size), np.empty(size), np.empty((size, 3))
        overlap, m = _gated_line_terms(
            _cos_sin_xy(pose),
            self.scene,
            self.model._padded,
            self.model._beam_geometry,
            gate,
            dist,
            e,
            J,
        )
        return overlap, dist[:m], e[:m], J[:m]


@njit(cache=True, nogil=True)
def _line_term(
    pose: F64, x_s: float, y_s: float, padded: F64, geometry: F64
) -> tuple[float, float, float, float, float]:
    """A scene point (``x_s``, ``y_s``, sensor frame) moved by ``pose`` = (cos, sin, x, y) and
    associated with the padded model (`ModelScan._nearest`, ±1 beam): its squared distance to
    the model point, its point-to-line residual and the residual's Jacobian in (x, y, yaw
    about the sensor position)."""
    c, s, x0, y0 = pose[0], pose[1], pose[2], pose[3]
    x = c * x_s - s * y_s + x0
    y = s * x_s + c * y_s + y0
    b, d2 = _nearest_slot(padded, geometry, 1, x, y)
    nx, ny = padded[2, b], padded[3, b]
    e = nx * (x - padded[0, b]) + ny * (y - padded[1, b])
    return d2, e, nx, ny, ny * (x - x0) - nx * (y - y0)


@njit(cache=True, nogil=True)
def _gated_line_terms(
    pose: F64,
    scene: F64,
    padded: F64,
    geometry: F64,
    gate: float,
    dist: F64,
    e: F64,
    J: F64,
) -> tuple[int, int]:
    """`_line_term` of every scene point ((2, N), sensor frame): of those within ``gate`` of their model point, in
    order, the distance, residual and Jacobian go to the first rows of ``dist``, ``e``, ``J``.
    Returns the overlap (points with a model point) and how many rows were written."""
    overlap = 0
    m = 0
    for k in range(scene.shape[1]):
        d2, ek, j0, j1, j2 = _line_term(pose, scene[0, k], scene[1, k], padded, geometry)
        if d2 < _FAR_D2:
            overlap += 1
        d = math.sqrt(d2)
        if d < gate:
            dist[m], e[m] = d, ek
            J[m, 0], J[m, 1], J[m, 2] = j0, j1, j2
            m += 1
    return overlap, m


@njit(cache=True, nogil=True)
def _huber_normal_equations(
    pose: F64,
    scene: F64,
    padded: F64,
    geometry: F64,
    gate: float,
    huber: float,
    H: F64,
    g: F64,
) -> int:
    """Adds JᵀWJ and JᵀWe of the scene points within ``gate`` of their model point
    (`_line_term`; Huber weights W, threshold ``huber``) to ``H`` (3, 3) and ``g`` (3,).
    Returns how many points took part."""
    m = 0
    for k in range(scene.shape[1]):
        d2, e, j0, j1, j2 = _line_term(pose, scene[0, k], scene[1, k], padded, geometry)
        if not math.sqrt(d2) < gate:
            continue
        ae = abs(e)
        w = 1.0 if ae <= huber else huber / max(ae, 1e-12)
        wj0, wj1, wj2 = w * j0, w * j1, w * j2
        H[0, 0] += wj0 * j0
        H[0, 1] += wj0 * j1
        H[0, 2] += wj0 * j2
        H[1, 1] += wj1 * j1
        H[1, 2] += wj1 * j2
        H[2, 2] += wj2 * j2
        g[0] += wj0 * e
        g[1] += wj1 * e
        g[2] += wj2 * e
        m += 1
    H[1, 0], H[2, 0], H[2, 1] = H[0, 1], H[0, 2], H[1, 2]
    return m


def icp_point_to_line(
    model: ModelScan,
    scene: F64,
    pose0: F64,
    *,
    prediction: F64 | None = None,
    iterations: int = 20,
    max_distance: float = 0.3,
    min_distance: float = 0.05,
    inlier_distance: float = 0.1,
    huber: float = 0.02,
    prior_sigma_xy: float = 0.01,
    prior_sigma_yaw: float = math.radians(0.5),
    range_sigma: float = 0.01,
    tolerance: float = 1e-4,
    weak_axis_search: float = 0.0,
) -> IcpResult:
    """Align ``scene`` ((N, 2) points in the sensor frame) to ``model`` from ``pose0``.

    The correspondence gate shrinks from ``max_distance`` to ``min_distance`` (halving per
    iteration); residuals get Huber weights (threshold ``huber``, metres). ``prediction`` (default
    ``pose0``) is a prior with σ ``prior_sigma_xy`` (m) and ``prior_sigma_yaw`` (rad) against
    residuals of σ ``range_sigma`` (m). Stops when the update is below ``tolerance`` (m, rad).
    With ``weak_axis_search`` > 0 (m), a weakly observed translation is checked by a vote of
    the returns that see it (`_weak_axis_vote`) and, when it finds a better shift, the final
    gate's iterations run again from there.
    """
    pose = np.asarray(pose0, np.float64).copy()
    pred = pose.copy() if prediction is None else np.asarray(prediction, np.float64)
    P = np.diag(
        [
            (range_sigma / prior_sigma_xy) ** 2,
            (range_sigma / prior_sigma_xy) ** 2,
            (range_sigma / prior_sigma_yaw) ** 2,
        ]
    )
    H = np.zeros((3, 3))
    it = 0
    gate = max_distance
    cost = _Objective(
        model,
        np.ascontiguousarray(scene.T, np.float64),
        pred,
        P,
        huber,
    )
    for it in range(1, iterations + 1):  # noqa: B007 (the count is reported)
        delta = cost.step(pose, gate)
        if delta is None:
            break
        pose = pose + delta
        gate = max(min_distance, gate * 0.5)
        if gate <= min_distance and max(map(abs, delta.tolist())) < tolerance:
            break
    # quality at the solution (after a weak-axis vote's restart, if one moved it)
    overlap, dist, e, J = cost.at(pose, max_distance)
    if weak_axis_search > 0:
        start = _weak_axis_vote(pose, e, J, dist < min_distance, search=weak_axis_search)
        moved = None if start is None else cost.refine_at_gate(start, min_distance)
        if moved is not None:
            pose = moved
            overlap, dist, e, J = cost.at(pose, max_distance)
    # inliers: within the first gate of a model point and ``inlier_distance`` of its line (the
    # model may be sampled sparsely: its points can be far apart along a wall)
    inl = np.abs(e) < inlier_distance
    n_in = int(np.count_nonzero(inl))
    degenerate = 0
    if n_in >= 3:
        H = J[inl].T @ J[inl]
        rms = float(np.sqrt(np.mean(e[inl] * e[inl])))
        # directions where the data carry less information than the prediction
        degenerate = _count_below(H, float(P[0, 0]))
    else:
        rms = math.inf
    return IcpResult(
        pose=pose,
        inlier_ratio=n_in / overlap if overlap else 0.0,
        rms=rms,
        overlap=overlap,
        information=H,
        degenerate=degenerate,
        iterations=it,
    )
