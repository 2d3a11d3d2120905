"""The carrier's walk: closed routes through the building, smoothed, timed, with a human gait.

A route is a closed polyline of waypoints; it is resampled, smoothed with a circular Gaussian
(so turns are gradual), and walked at a speed chosen so that a whole number of laps fits the
survey: the walk starts and ends at the same place. Gait terms ride on the path pose: vertical
bob at the step frequency, roll sway and yaw wobble at the stride frequency (half of it),
pitch nod at the step frequency, a little sideways sway, all scaled by the walking speed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from lasermap_cli.geometry.trajectory import Trajectory

__all__ = [
    "PEOPLE_ROUTES",
    "ROUTES",
    "ClosedPath",
    "PeopleModel",
    "carrier_trajectory",
    "smooth_route",
]

F64 = NDArray[np.float64]

# closed walks of the carrier (first waypoint = start = end), in the building of `scene`
ROUTES: dict[str, list[tuple[float, float]]] = {
    # a lap around the pillar in the middle of the atrium
    "atrium": [(34.2, 10.4), (36.2, 10.4), (36.2, 13.6), (32.2, 13.6), (32.2, 10.4)],
    # around the east core block with a bulge into the atrium
    "east": [
        (18.0, 8.2),
        (28.0, 8.2),
        (31.5, 9.5),
        (31.5, 14.5),
        (28.0, 15.8),
        (15.0, 15.8),
        (15.0, 8.2),
    ],
    # rooms, corridors, atrium, the west hall and a second loop through the cross corridor
    "tour": [
        (8.0, 8.2),
        (14.5, 8.2),
        (14.5, 7.0),
        (14.5, 5.6),
        (18.2, 5.6),
        (18.2, 1.9),
        (12.0, 1.9),
        (12.0, 5.6),
        (14.5, 5.6),
        (14.5, 7.0),
        (14.5, 8.2),
        (25.0, 8.2),
        (25.0, 7.0),
        (25.0, 5.2),
        (22.0, 5.2),
        (22.0, 1.2),
        (27.8, 1.2),
        (27.8, 4.3),
        (25.0, 5.2),
        (25.0, 7.0),
        (25.0, 8.2),
        (28.0, 8.2),
        (31.5, 8.6),
        (37.0, 9.3),
        (41.3, 11.0),
        (41.5, 17.5),
        (36.0, 17.5),
        (31.5, 15.5),
        (28.0, 15.8),
        (24.5, 15.8),
        (24.5, 17.0),
        (24.5, 18.6),
        (28.0, 18.6),
        (28.0, 22.2),
        (23.8, 22.2),
        (23.6, 18.6),
        (24.5, 18.6),
        (24.5, 17.0),
        (24.5, 15.8),
        (16.0, 15.8),
        (16.0, 17.0),
        (16.0, 18.8),
        (18.5, 18.8),
        (18.5, 22.6),
        (12.5, 22.6),
        (12.5, 19.8),
        (16.0, 18.8),
        (16.0, 17.0),
        (16.0, 15.8),
        (3.1, 15.8),
        (3.1, 8.2),
        (15.0, 8.2),
        (15.0, 15.8),
        (3.1, 15.8),
        (3.1, 8.2),
    ],
}

# closed paths of the people walking around (corridor rings and the atrium)
PEOPLE_ROUTES: list[list[tuple[float, float]]] = [
    [(31.8, 10.5), (37.0, 10.5), (37.0, 17.0), (31.8, 17.0)],
    [(15.0, 8.0), (28.3, 8.0), (28.3, 16.0), (15.0, 16.0)],
    [(3.3, 8.4), (15.2, 8.4), (15.2, 15.6), (3.3, 15.6)],
    [(2.9, 7.9), (27.6, 7.9), (27.6, 16.1), (2.9, 16.1)],
]


@dataclass(frozen=True)
class ClosedPath:
    """A smooth closed 2D path sampled by arc length: xy (M, 2) at s (M,), total length."""

    s: F64
    xy: F64
    heading: F64  # unwrapped tangent direction, rad
    length: float
    turn: float  # heading change over one lap (±2π for a simple loop)

    def at(self, s: F64) -> tuple[F64, F64]:
        """Positions (N, 2) and headings (N,) at arc lengths ``s`` (wrapped onto the loop;
        the heading is continuous across laps)."""
        s = np.asarray(s, dtype=np.float64)
        laps = np.floor(s / self.length)
        u = s - laps * self.length
        x = np.interp(u, self.s, self.xy[:, 0])
        y = np.interp(u, self.s, self.xy[:, 1])
        heading = np.interp(u, self.s, self.heading) + laps * self.turn
        return np.column_stack([x, y]), heading


def smooth_route(
    waypoints: list[tuple[float, float]], sigma: float = 0.6, ds: float = 0.05
) -> ClosedPath:
    """Resample the closed polyline every ``ds`` m and smooth it with a circular Gaussian."""
    pts = np.asarray([*waypoints, waypoints[0]], dtype=np.float64)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(int(np.ceil(cum[-1] / ds)), 8)
    s = np.linspace(0.0, cum[-1], n, endpoint=False)
    raw = np.column_stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])])
    smooth = gaussian_filter1d(raw, sigma / ds, axis=0, mode="wrap")
    closed = np.vstack([smooth, smooth[:1]])
    seg2 = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    cum2 = np.concatenate([[0.0], np.cumsum(seg2)])
    tangent = np.roll(smooth, -1, axis=0) - np.roll(smooth, 1, axis=0)
    angle = np.arctan2(tangent[:, 1], tangent[:, 0])
    heading = np.unwrap(np.concatenate([angle, angle[:1]]))
    return ClosedPath(
        s=cum2,
        xy=closed,
        heading=heading,
        length=float(cum2[-1]),
        turn=float(heading[-1] - heading[0]),
    )


def _plan(
    duration: float, stand: float, ramp: float, speed: float, route: str = "auto"
) -> tuple[str, int, float]:
    """Route, laps and cruise speed so that whole laps fit the walking time: the speed nearest
    the nominal one, preferring fewer laps (a tour over repeating a short loop)."""
    walking = max(duration - 2.0 * stand - ramp, 1e-3)
    names = list(ROUTES) if route == "auto" else [route]
    best: tuple[float, str, int, float] | None = None
    for name in names:
        length = smooth_route(ROUTES[name]).length
        for laps in range(1, 6):
            v = laps * length / walking
            score = abs(np.log(v / speed)) + 0.05 * (laps - 1)
            if best is None or score < best[0]:
                best = (score, name, laps, v)
    assert best is not None
    _, name, laps, v = best
    if not 0.85 * speed <= v <= 1.2 * speed:  # no closed walk fits: walk part of a route
        if route == "auto":
            name = min(ROUTES, key=lambda k: smooth_route(ROUTES[k]).length)
        return name, 0, speed
    return name, laps, v


def _smooth_noise(
    rng: np.random.Generator, t: F64, amplitude: float, f_lo: float, f_hi: float, n: int = 6
) -> F64:
    """A seeded band-limited random signal of RMS ≈ ``amplitude`` (sum of sinusoids)."""
    freqs = rng.uniform(f_lo, f_hi, n)
    phases = rng.uniform(0.0, 2.0 * np.pi, n)
    out = np.sin(2.0 * np.pi * freqs[None, :] * t[:, None] + phases[None, :]).sum(axis=1)
    return amplitude * out * np.sqrt(2.0 / n)


def carrier_trajectory(
    *,
    duration: float,
    start_time: float,
    rate: float,
    walk_speed: float,
    stand_time: float,
    base_height: float,
    step_frequency: float,
    bob_amplitude: float,
    roll_amplitude_deg: float,
    pitch_amplitude_deg: float,
    yaw_amplitude_deg: float,
    lateral_amplitude: float,
    rng: np.random.Generator,
    route: str = "auto",
    start_fraction: float = 0.0,
    reverse: bool = False,
) -> tuple[Trajectory, dict[str, float | str | int]]:
    """base_link in world sampled at ``rate`` Hz over [start_time, start_time + duration].

    ``route`` names one of `ROUTES` or "auto" (the best fit for the duration). A second walk
    starts ``start_fraction`` of the way round the route and walks it backwards if ``reverse``
    (the defaults are the first walk's: from the first waypoint, forwards).
    Returns the trajectory and a summary (route, laps, cruise speed, length walked).
    """
    ramp = min(1.0, max(duration - 2 * stand_time, 0.0) / 3)
    route, laps, v = _plan(duration, stand_time, ramp, walk_speed, route)
    path = smooth_route(ROUTES[route][::-1] if reverse else ROUTES[route])
    n = int(np.floor(duration * rate)) + 1
    tau = np.arange(n, dtype=np.float64) / rate
    # speed: stand, raised-cosine ramp up, cruise, ramp down, stand
    t_walk_end = duration - stand_time
    up = np.clip((tau - stand_time) / max(ramp, 1e-6), 0.0, 1.0)
    down = np.clip((t_walk_end - tau) / max(ramp, 1e-6), 0.0, 1.0)
    gain = 0.5 * (1.0 - np.cos(np.pi * np.minimum(up, down)))
    speed = v * gain
    s = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) / rate)])
    if laps > 0:  # end exactly back at the start
        s *= laps * path.length / max(s[-1], 1e-9)
    if start_fraction:
        s = s + start_fraction * path.length
    xy, heading = path.at(s)
    k = np.clip(speed / walk_speed, 0.0, 1.3)  # gait strength

    f = step_frequency * (1.0 + _smooth_noise(rng, tau, 0.02, 0.02, 0.1))
    phase = 2.0 * np.pi * np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) / rate)])
    phase += rng.uniform(0.0, 2.0 * np.pi)
    deg = np.pi / 180.0
    stride = 0.5 * phase
    z = base_height + bob_amplitude * k * np.cos(phase) + _smooth_noise(rng, tau, 0.003, 0.05, 0.3)
    lateral = lateral_amplitude * k * np.sin(stride)
    roll = roll_amplitude_deg * deg * k * np.sin(stride + 0.3) + _smooth_noise(
        rng, tau, 0.15 * deg, 0.05, 0.4
    )
    pitch = (
        pitch_amplitude_deg * deg * k * np.sin(phase + 0.8)
        + 0.8 * deg * k  # leaning forward while walking
        + _smooth_noise(rng, tau, 0.15 * deg, 0.05, 0.4)
    )
    yaw = (
        heading
        + yaw_amplitude_deg * deg * k * np.sin(stride + 1.1)
        + _smooth_noise(rng, tau, 0.2 * deg, 0.05, 0.3)
    )
    left = np.column_stack([-np.sin(heading), np.cos(heading)])
    xy = xy + lateral[:, None] * left
    rotations = Rotation.from_euler("xyz", np.column_stack([roll, pitch, yaw]))
    trajectory = Trajectory(start_time + tau, rotations, np.column_stack([xy, z]))
    walked = float(s[-1] - s[0])
    summary: dict[str, float | str | int] = {
        "route": route,
        "laps": laps,
        "cruise_speed": float(v),
        "length_m": walked,
        "route_length_m": path.length,
    }
    if start_fraction or reverse:  # keys of a second walk only: a first walk's summary as before
        summary.update(start_fraction=float(start_fraction), reverse=int(reverse))
    return trajectory, summary


@dataclass(frozen=True)
class PeopleModel:
    """People walking closed paths at constant speed: `centres(times)` → (N, P, 2).

    With ``carrier`` (times → (N, 2) positions of the surveyor, same frame) a person who would
    come closer than ``clearance`` (centre to carrier) steps aside onto that circle and back
    onto the path once past: people do not walk through the surveyor (and the scanners).
    """

    paths: tuple[ClosedPath, ...]
    offsets: F64  # arc length at t0, m
    speeds: F64  # signed m/s (negative: walking the loop backwards)
    t0: float
    carrier: Callable[[F64], F64] | None = None
    clearance: float = 0.0

    def centres(self, times: F64) -> F64:
        times = np.asarray(times, dtype=np.float64)
        out = np.empty((len(times), len(self.paths), 2))
        carrier = self.carrier(times) if self.carrier is not None and self.clearance > 0 else None
        for i, path in enumerate(self.paths):
            s = self.offsets[i] + self.speeds[i] * (times - self.t0)
            xy, heading = path.at(s)
            out[:, i] = xy if carrier is None else self._step_aside(xy, heading, carrier)
        return out

    def _step_aside(self, xy: F64, heading: F64, carrier: F64) -> F64:
        """``xy`` moved sideways (across the walking direction) onto the ``clearance`` circle
        around ``carrier`` where it is inside it, on the side the person passes on (their
        left when the path runs straight through the carrier)."""
        away = xy - carrier
        close = np.flatnonzero(away[:, 0] ** 2 + away[:, 1] ** 2 < self.clearance**2)
        if len(close) == 0:
            return xy
        h = heading[close]
        forward = np.column_stack([np.cos(h), np.sin(h)])
        left = np.column_stack([-forward[:, 1], forward[:, 0]])
        along = np.einsum("ij,ij->i", away[close], forward)
        across = np.einsum("ij,ij->i", away[close], left)
        side = np.where(across >= 0.0, 1.0, -1.0)
        lateral = side * np.sqrt(np.maximum(self.clearance**2 - along**2, 0.0))
        out = xy.copy()
        out[close] = carrier[close] + along[:, None] * forward + lateral[:, None] * left
        return out

    @classmethod
    def random(cls, count: int, t0: float, rng: np.random.Generator) -> PeopleModel:
        paths = tuple(smooth_route(PEOPLE_ROUTES[i % len(PEOPLE_ROUTES)]) for i in range(count))
        offsets = np.array([rng.uniform(0.0, p.length) for p in paths])
        speeds = rng.uniform(1.1, 1.3, count) * rng.choice([-1.0, 1.0], count)
        return cls(paths, offsets, speeds, t0)
