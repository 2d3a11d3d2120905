"""Ray-casting a virtual scan from the TSD grid (the tracking model).

For every beam of the profiler's own geometry the zero crossing of the signed distance along
the ray is found (KinectFusion, Newcombe et al. 2011, §3.4: march, detect the + → − sign change,
interpolate linearly between the two samples that bracket it). Vectorised over all beams:
beams with a range hint (the last scan's measurement from the same pose) start next to it and
need a handful of samples; the others march coarsely in steps below the truncation band width.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.slam2d.tsd_grid import TsdGrid

__all__ = ["raycast"]

F64 = NDArray[np.float64]


def _refine(
    grid: TsdGrid, origin: F64, dirs: F64, t: F64, t_min: float, t_max: float
) -> tuple[F64, NDArray[np.bool_]]:
    """Zero crossings near ``t`` along ``dirs``: two steps along the signed distance, then a bracket."""
    ok = np.ones(len(t), bool)
    for _ in range(2):
        s, known = grid.sample(origin + t[:, None] * dirs)
        ok &= known
        t = t + np.where(known, s, 0.0)
    h = grid.cell_size
    m = len(t)
    s01, k01 = grid.sample(origin + np.concatenate([t - h, t + h])[:, None] * np.tile(dirs, (2, 1)))
    s0, s1, k0, k1 = s01[:m], s01[m:], k01[:m], k01[m:]
    ok &= k0 & k1 & (s0 > 0) & (s1 <= 0)
    denom = np.where(ok, s0 - s1, 1.0)
    r = (t - h) + 2 * h * np.where(ok, s0, 0.0) / denom
    ok &= (r >= t_min) & (r <= t_max)
    return r, ok


def raycast(
    grid: TsdGrid,
    origin: F64,
    yaw: float,
    angles: F64,
    *,
    range_min: float,
    range_max: float,
    hints: F64 | None = None,
    march_beams: bool = True,
) -> F64:
    """Ranges (NaN where the ray meets no surface) of a virtual scan from the sensor at ``origin``.

    ``angles`` are the beam angles in the sensor frame (rad), ``yaw`` the sensor heading in the
    grid frame. ``hints`` (optional, NaN where none) are expected ranges, e.g. the previous scan's
    measurement from the same pose; beams without a usable hint march from ``range_min`` to
    ``range_max`` in steps of 1.8·truncation (one sample inside the ±truncation band) when ``march_beams`` is set.
    """
    a = yaw + angles
    dirs = np.column_stack([np.cos(a), np.sin(a)])
    out = np.full(len(angles), np.nan)
    todo = np.ones(len(angles), bool)
    if hints is not None:
        hinted = np.isfinite(hints)
        idx = np.flatnonzero(hinted)
        if len(idx):
            r, ok = _refine(grid, origin, dirs[idx], hints[idx], range_min, range_max)
            out[idx[ok]] = r[ok]
            todo[idx[ok]] = False
    if not march_beams:
        return out
    idx = np.flatnonzero(todo)
    if len(idx) == 0:
        return out
    step = 1.8 * grid.truncation
    ts = np.arange(range_min, range_max, step)
    if len(ts) == 0:
        return out
    pts = (origin[None, None, :] + ts[None, :, None] * dirs[idx][:, None, :]).reshape(-1, 2)
    # most samples lie in unknown space (the grid stores only the band around surfaces): one
    # lookup rules them out, the bilinear sample runs on the rest
    cand = np.flatnonzero(grid.weight_at(pts) > 0)
    s, known = grid.sample(pts[cand])
    value = np.zeros(len(pts))
    value[cand] = s
    in_band = np.zeros(len(pts), bool)
    in_band[cand] = known & (np.abs(s) < grid.truncation * 0.999)
    band = in_band.reshape(len(idx), len(ts))
    has = band.any(axis=1)
    if not np.any(has):
        return out
    rows = np.flatnonzero(has)
    first = np.argmax(band[rows], axis=1)
    start = ts[first] + value[rows * len(ts) + first]
    r, ok = _refine(grid, origin, dirs[idx[rows]], start, range_min, range_max)
    out[idx[rows[ok]]] = r[ok]
    return out
