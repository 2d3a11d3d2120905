"""A walking carrier's gait as a prior of the semi-rigid solve.

A person carrying the rig sways (body roll) at the stride frequency and nods (body pitch) and
bobs (height) at the step frequency, twice the stride's. The cloud fixes a slice's turn about
its own scan line's azimuth only through the walls the line cuts obliquely (a vertical line's
points move out of its plane and so along a wall it faces squarely, or along the floor), so a
random walk of the correction cannot carry the sway through the stretches where the head looks
along the swaying axis: it flattens the sway there (measured: 0.73° of the 0.82° rotation error
of the sample survey was about the scan line's azimuth).

The prior here penalises, per channel ``s`` (the correction's body roll, body pitch and height),
the residual of the oscillator ``D(D² + ω²) s = 0``, with ``D`` the time derivative taken by
finite differences over four consecutive slices: a sinusoid at ``ω`` of any amplitude and phase
costs nothing, nor does a constant offset (the lean of a walking person), so the sway fitted where
the cloud sees it carries on where it does not; slow changes cost as a random walk of
``σ/ω²``, other frequencies more. The sway, the nod and the lean grow with the walking speed
and vanish when the carrier stands, so the tilt channels hold the tilt over the *gait strength*
(the input trajectory's speed over its cruising speed): standing, a sway costs ten times more
(measured on the sample survey: the plain oscillator let the sway ring on for a second after the
walk stopped, which was half of the remaining rotation error).

The step frequency is estimated from the input trajectory: the planar SLAM tracks the heading's
wobble and the sideways sway at the stride frequency (`estimate_step_frequency`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.semirigid.linear import NormalEquations

__all__ = ["GaitPrior", "estimate_step_frequency", "gait_strength", "with_carrier_lean"]

F64 = NDArray[np.float64]

# coefficients of D³ and D over four consecutive samples, per power of the spacing h
_D3 = np.array([-1.0, 3.0, -3.0, 1.0])
_D1 = np.array([0.0, -1.0, 1.0, 0.0])
_HIGH_PASS_S = 0.3  # σ of the Gaussian whose low-pass is taken out before the spectrum, s
_MAX_GAP = 1.5  # a stencil spans no gap between slices longer than this many spacings
_MIN_STRENGTH = 0.1  # the gait strength's floor (standing still), as a share of cruising


def _uniform(node_times: F64) -> tuple[F64, float]:
    """A uniform time grid over the nodes at their median spacing, and that spacing."""
    h = float(np.median(np.diff(node_times)))
    n = int(np.floor((node_times[-1] - node_times[0]) / h)) + 1
    return node_times[0] + h * np.arange(n), h


def estimate_step_frequency(
    node_times: F64,
    R0: F64,
    t0: F64,
    *,
    band_hz: tuple[float, float] = (1.4, 2.8),
    min_peak_ratio: float = 10.0,
) -> float | None:
    """The carrier's step frequency (Hz) from the input trajectory ``R0`` (N, 3, 3), ``t0``
    (N, 3) at ``node_times``, or None when no gait shows.

    The heading and the sideways position, high-passed, share a spectral peak at the stride
    frequency (half the step's, searched within ``band_hz``/2); the peak must stand
    ``min_peak_ratio`` times above the median power of that band and ten strides must fit in
    the survey. The peak is refined by a parabola through the log power of its bins."""
    if len(node_times) < 16:
        return None
    grid, h = _uniform(node_times)
    lo, hi = band_hz[0] / 2.0, band_hz[1] / 2.0
    if grid[-1] - grid[0] < 10.0 / lo or 1.0 / (2.0 * h) <= hi:
        return None
    yaw = np.unwrap(np.arctan2(R0[:, 1, 0], R0[:, 0, 0]))
    heading = np.interp(grid, node_times, yaw)
    xy = np.column_stack([np.interp(grid, node_times, t0[:, k]) for k in range(2)])

    def high_pass(x: F64) -> F64:
        return x - gaussian_filter1d(x, _HIGH_PASS_S / h, axis=0)

    sideways = np.einsum(
        "ni,ni->n", high_pass(xy), np.column_stack([-np.sin(heading), np.cos(heading)])
    )
    window = np.hanning(len(grid))
    freq = np.fft.rfftfreq(len(grid), h)
    power = np.zeros(len(freq))
    for signal in (high_pass(heading), sideways):
        scale = float(np.sqrt(np.mean(signal**2)))
        if scale > 0:
            power += np.abs(np.fft.rfft(window * signal / scale)) ** 2
    band = np.flatnonzero((freq >= lo) & (freq <= hi))
    if len(band) < 5:
        return None
    k = int(band[np.argmax(power[band])])
    if power[k] < min_peak_ratio * np.median(power[band]):
        return None
    stride = float(freq[k])
    if 0 < k < len(freq) - 1 and np.all(power[k - 1 : k + 2] > 0):
        a, b, c = np.log(power[k - 1 : k + 2])
        stride += 0.5 * (a - c) / (a - 2.0 * b + c) * (freq[1] - freq[0])
    return 2.0 * stride


def _stencil_starts(node_times: F64, h: float) -> NDArray[np.int64]:
    """First nodes of the four-node stencils that span no gap between slices."""
    gaps = np.diff(node_times) > _MAX_GAP * h
    spans_gap = np.convolve(gaps.astype(np.int64), np.ones(3, np.int64), mode="valid") > 0
    return np.flatnonzero(~spans_gap).astype(np.int64)


def gait_strength(node_times: F64, t0: F64) -> F64:
    """How strongly the carrier walks at each node: the horizontal speed of the input
    trajectory, smoothed over ≈1 s, over its 90th percentile (0 standing, ≈1 cruising)."""
    grid, h = _uniform(node_times)
    xy = np.column_stack([np.interp(grid, node_times, t0[:, k]) for k in range(2)])
    speed = np.linalg.norm(np.gradient(xy, h, axis=0), axis=1)
    speed = gaussian_filter1d(speed, 0.5 / h)
    cruise = float(np.percentile(speed, 90))
    if cruise <= 0:
        return np.zeros(len(node_times))
    return np.interp(node_times, grid, speed / cruise)


def with_carrier_lean(trajectory: Trajectory, lean_deg: float) -> Trajectory:
    """``trajectory`` with the body pitched forward by ``lean_deg × gait strength`` about its
    own y axis: a walker leans into the walk and stands upright, which a planar SLAM cannot
    see (the rig file's ``carrier_lean_deg``, estimated by calibrate's ``lean`` parameter)."""
    if not lean_deg or len(trajectory) < 2:
        return trajectory
    strength = gait_strength(trajectory.times, trajectory.translations)
    pitch = Rotation.from_rotvec(np.outer(np.radians(lean_deg) * strength, [0.0, 1.0, 0.0]))
    return Trajectory(trajectory.times, trajectory.rotations * pitch, trajectory.translations)


@dataclass(frozen=True)
class GaitPrior:
    """The gait prior over the slices of one input trajectory (`GaitPrior.build`), added to
    each outer iteration's normal equations by `add_terms`."""

    step_hz: float
    spacing: float  # h, the median slice spacing, s
    t0: F64  # (N, 3) input rig positions (the centred map frame of `refine_trajectory`)
    forward: F64  # (N, 3) the rig's horizontal forward axis in the map
    left: F64  # (N, 3) its horizontal left axis
    strength: F64  # (N,) the gait strength, at least `_MIN_STRENGTH`
    first: NDArray[np.int64]  # first nodes of the stencils
    sigma_tilt: float  # rad/s^2.5
    sigma_height: float  # m/s^2.5

    @classmethod
    def build(
        cls,
        node_times: F64,
        R0: F64,
        t0: F64,
        step_hz: float,
        *,
        sigma_tilt: float,
        sigma_height: float,
    ) -> GaitPrior:
        """The prior for the input poses ``R0`` (N, 3, 3), ``t0`` (N, 3) at ``node_times``."""
        h = float(np.median(np.diff(node_times))) if len(node_times) > 1 else 1.0
        yaw = np.arctan2(R0[:, 1, 0], R0[:, 0, 0])
        zero = np.zeros(len(yaw))
        first = _stencil_starts(node_times, h) if len(node_times) >= 4 else np.zeros(0, np.int64)
        return cls(
            step_hz=float(step_hz),
            spacing=h,
            t0=t0,
            forward=np.column_stack([np.cos(yaw), np.sin(yaw), zero]),
            left=np.column_stack([-np.sin(yaw), np.cos(yaw), zero]),
            strength=np.maximum(gait_strength(node_times, t0), _MIN_STRENGTH),
            first=first,
            sigma_tilt=sigma_tilt,
            sigma_height=sigma_height,
        )

    def add_terms(self, eq: NormalEquations, R: F64, t: F64) -> None:
        """Add the prior on the current corrections ``C_i = (R_i, t_i)``.

        Channels, each the residual of ``D(D² + ω²)s`` weighted ``h/σ²``: the correction's
        rotation about the rig's forward axis (roll, ω of the stride) and about its left axis
        (pitch, ω of the step), both over the gait strength and with ``σ = sigma_tilt``, and
        the rig's height (ω of the step, ``σ = sigma_height``)."""
        if len(self.first) == 0:
            return
        h = self.spacing
        theta = Rotation.from_matrix(R).as_rotvec()
        rig = np.einsum("nij,nj->ni", R, self.t0) + t
        # d(height of the rig)/dξ = (e_z, p × e_z): δp = δt + ω × p
        zero = np.zeros(len(rig))
        height_row = np.column_stack([zero, zero, zero + 1.0, rig[:, 1], -rig[:, 0], zero])
        stride, step = np.pi * self.step_hz, 2.0 * np.pi * self.step_hz
        tilt, height = self.sigma_tilt, self.sigma_height
        channels = (  # the value, its Jacobian row, ω, σ, what the value is divided by
            (_along(self.forward, theta), _rotation_row(self.forward), stride, tilt, self.strength),
            (_along(self.left, theta), _rotation_row(self.left), step, tilt, self.strength),
            ((rig - self.t0)[:, 2], height_row, step, height, zero + 1.0),
        )
        slots = self.first[:, None] + np.arange(len(_D3))
        for value, row, omega, sigma, divisor in channels:
            c = _D3 / h**3 + omega**2 * _D1 / h
            scaled = c[None, :] / divisor[slots]  # (K, 4): each slot's coefficient
            residual = np.einsum("kj,kj->k", scaled, value[slots])
            J = scaled[:, :, None] * row[slots]
            eq.add_stencil_terms(self.first, J, residual, np.full(len(self.first), h / sigma**2))


def _along(axis: F64, rotvec: F64) -> F64:
    """The component of each rotation vector about its node's ``axis``."""
    return np.einsum("ni,ni->n", axis, rotvec)


def _rotation_row(axis: F64) -> F64:
    """Jacobian rows (N, 6) of a correction's rotation about ``axis`` (N, 3) in its twist."""
    return np.concatenate([np.zeros_like(axis), axis], axis=1)
