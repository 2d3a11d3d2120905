"""Ray-casting a virtual scan from the TSD grid (the tracking model).

For every beam of the profiler's own geometry the zero crossing of the signed distance along
the ray is found (KinectFusion, Newcombe et al. 2011, §3.4: march, detect the + → − sign change,
interpolate linearly between the two samples that bracket it), one compiled loop over the
beams: beams with a range hint (the last scan's measurement from the same pose) start next to
it and need a handful of samples; the others march coarsely in steps below the truncation
band width and stop at the first sample inside the band.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from lasermap_cli.slam2d.tsd_grid import TsdGrid, bilinear_at, weight_of_cell

__all__ = ["raycast"]

F64 = NDArray[np.float64]


@njit(cache=True, nogil=True)
def _refine(
    sdf: NDArray[np.float32],
    inv_cell: float,
    gx0: int,
    gy0: int,
    origin: F64,
    dirs: F64,
    t: F64,
    t_min: float,
    t_max: float,
    beams: NDArray[np.intp],
    out: F64,
) -> NDArray[np.bool_]:
    """Zero crossings near ``t`` along ``dirs``: two steps along the signed distance, then the
    bracket of the samples one cell before and after; the range goes to ``out[beams[k]]``.
    Returns where one was found."""
    h = 1.0 / inv_cell
    found = np.zeros(len(t), np.bool_)
    ox, oy = origin[0], origin[1]
    for k in range(len(t)):
        dx, dy = dirs[k, 0], dirs[k, 1]
        tk = t[k]
        ok = True
        for _ in range(2):
            s, known = bilinear_at(sdf, inv_cell, gx0, gy0, ox + tk * dx, oy + tk * dy)
            if known:
                tk = tk + s
            else:
                ok = False
        if not ok:
            continue
        s0, k0 = bilinear_at(sdf, inv_cell, gx0, gy0, ox + (tk - h) * dx, oy + (tk - h) * dy)
        s1, k1 = bilinear_at(sdf, inv_cell, gx0, gy0, ox + (tk + h) * dx, oy + (tk + h) * dy)
        if not (k0 and k1 and s0 > 0 and s1 <= 0):
            continue
        r = (tk - h) + 2 * h * s0 / (s0 - s1)
        if r >= t_min and r <= t_max:
            out[beams[k]] = r
            found[k] = True
    return found


@njit(cache=True, nogil=True)
def _march(
    sdf: NDArray[np.float32],
    weight: NDArray[np.float32],
    inv_cell: float,
    gx0: int,
    gy0: int,
    origin: F64,
    dirs: F64,
    ts: F64,
    band: float,
) -> tuple[F64, NDArray[np.bool_]]:
    """Along each ray, the first sample at ``ts`` inside the ±``band`` of a surface (most lie in
    unknown cells: one weight lookup rules them out), moved by its signed distance towards
    the surface; and whether there was one."""
    start = np.zeros(len(dirs))
    has = np.zeros(len(dirs), np.bool_)
    ox, oy = origin[0], origin[1]
    for k in range(len(dirs)):
        dx, dy = dirs[k, 0], dirs[k, 1]
        for j in range(len(ts)):
            x = ox + ts[j] * dx
            y = oy + ts[j] * dy
            if weight_of_cell(weight, inv_cell, gx0, gy0, x, y) <= 0:
                continue
            s, known = bilinear_at(sdf, inv_cell, gx0, gy0, x, y)
            if known and abs(s) < band:
                start[k] = ts[j] + s
                has[k] = True
                break
    return start, has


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
    rows, cols = grid.shape
    if rows < 2 or cols < 2:
        return out
    inv, gx0, gy0 = 1.0 / grid.cell_size, grid.gx0, grid.gy0
    origin = np.ascontiguousarray(origin, np.float64)
    if hints is not None:
        idx = np.flatnonzero(np.isfinite(hints))
        if len(idx):
            found = _refine(
                grid.sdf,
                inv,
                gx0,
                gy0,
                origin,
                dirs[idx],
                hints[idx],
                range_min,
                range_max,
                idx,
                out,
            )
            todo[idx[found]] = False
    if not march_beams:
        return out
    idx = np.flatnonzero(todo)
    ts = np.arange(range_min, range_max, 1.8 * grid.truncation)
    if len(idx) == 0 or len(ts) == 0:
        return out
    d = dirs[idx]
    start, has = _march(
        grid.sdf, grid.weight, inv, gx0, gy0, origin, d, ts, grid.truncation * 0.999
    )
    rows_ = np.flatnonzero(has)
    if len(rows_):
        _refine(
            grid.sdf,
            inv,
            gx0,
            gy0,
            origin,
            d[rows_],
            start[rows_],
            range_min,
            range_max,
            idx[rows_],
            out,
        )
    return out
