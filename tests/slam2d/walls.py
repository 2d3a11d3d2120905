"""A tiny 2D ray caster over wall segments, for fast slam2d unit tests (no simulator needed)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.io.records import LaserScan

F64 = NDArray[np.float64]


def room_walls() -> F64:
    """(S, 4) segments x0 y0 x1 y1: a 12 × 8 m room with a pillar and a few boxes."""
    segs = [
        (0, 0, 12, 0), (12, 0, 12, 8), (12, 8, 0, 8), (0, 8, 0, 0),
        (5, 3, 6, 3), (6, 3, 6, 4), (6, 4, 5, 4), (5, 4, 5, 3),
        (2, 6, 3.5, 7), (9, 1, 10.5, 2.5), (8, 6.5, 11, 6.5), (1, 1.5, 1, 3),
    ]  # fmt: skip
    return np.asarray(segs, np.float64)


def cast(walls: F64, origin: F64, angles: F64, max_range: float) -> F64:
    """Range of each ray to the nearest segment (inf when none within ``max_range``)."""
    d = np.column_stack([np.cos(angles), np.sin(angles)])  # (B, 2)
    p = walls[:, :2]
    e = walls[:, 2:] - p  # (S, 2)
    w = p - origin  # (S, 2)
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # (B, S)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[None, :, 0] * e[None, :, 1] - w[None, :, 1] * e[None, :, 0]) / den
        u = (w[None, :, 0] * d[:, None, 1] - w[None, :, 1] * d[:, None, 0]) / den
    hit = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
    r = np.where(hit, t, np.inf).min(axis=1)
    r[r > max_range] = np.inf
    return r


def loop_path(duration: float, rate: float, *, speed: float = 1.0) -> tuple[F64, F64]:
    """Times and (x, y, yaw) poses of a closed walk around the pillar (an ellipse)."""
    t = np.arange(0.0, duration, 1.0 / rate)
    w = speed / 3.2
    x = 6.0 + 3.5 * np.cos(w * t - math.pi / 2)
    y = 3.8 + 2.4 * np.sin(w * t - math.pi / 2) + 0.0
    dx = np.gradient(x, t)
    dy = np.gradient(y, t)
    yaw = np.unwrap(np.arctan2(dy, dx))
    return t, np.column_stack([x, y, yaw])


def make_scans(
    walls: F64,
    times: F64,
    poses: F64,
    *,
    beams: int = 541,
    fov_deg: float = 270.0,
    max_range: float = 20.0,
    noise: float = 0.01,
    seed: int = 0,
) -> list[LaserScan]:
    """One scan per pose (no motion during a scan: time_increment 0)."""
    rng = np.random.default_rng(seed)
    inc = math.radians(fov_deg) / (beams - 1)
    amin = -math.radians(fov_deg) / 2
    angles = amin + inc * np.arange(beams)
    out = []
    for t, (x, y, yaw) in zip(times, poses, strict=True):
        r = cast(walls, np.array([x, y]), yaw + angles, max_range)
        r = r + rng.normal(0, noise, beams) * np.isfinite(r)
        out.append(
            LaserScan(
                stamp=float(t),
                frame_id="profiler",
                angle_min=amin,
                angle_increment=inc,
                time_increment=0.0,
                scan_time=0.04,
                range_min=0.1,
                range_max=max_range,
                ranges=r.astype(np.float32),
            )
        )
    return out
