"""A growable 2D grid of truncated signed distances with weights (KinectFusion-style TSD).

The grid stores, per cell, the signed distance to the nearest surface (metres, positive in
front of the surface, truncated to ±``truncation``) and an integration weight; weight 0 means
unknown (its signed distance is NaN, so that a lookup needs no second gather to know whether a
cell is known). Integration follows Newcombe et al. 2011 (KinectFusion, eq. 7–9: back-project
the cell centre into the scan, ``sdf = r_beam − |c − o|``, weighted running average with a
weight cap), restricted to the cells near the measured points, with the projective distance
turned into the distance across the surface and grazing views down-weighted (`integrate_scan`).
The grid grows in whole tiles as surveys extend; cell indices stay global (``floor(x / cell)``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["TsdGrid", "integrate_scan"]

F64 = NDArray[np.float64]
# the cosine of the incidence is floored here: a return beyond 60° of incidence counts with a
# quarter of the weight and its distance along the ray is at most halved (lower floors let the
# grazing views pull a featureless corridor's axis: tests/slam2d/test_odometry_prior.py)
_MIN_INCIDENCE_COS = 0.5


class TsdGrid:
    """Signed distances ``sdf`` and weights ``weight`` on a regular grid, rows = y, columns = x."""

    def __init__(
        self,
        cell_size: float,
        truncation: float,
        *,
        max_weight: float = 50.0,
        tile: int = 64,
    ) -> None:
        if cell_size <= 0 or truncation < cell_size:
            raise ValueError("need cell_size > 0 and truncation >= cell_size")
        self.cell_size = float(cell_size)
        self.truncation = float(truncation)
        self.max_weight = float(max_weight)
        self.tile = int(tile)
        self.gx0 = 0  # global cell index of column 0
        self.gy0 = 0  # global cell index of row 0
        self.sdf = np.zeros((0, 0), np.float32)
        self.weight = np.zeros((0, 0), np.float32)
        # scratch for visiting each cell once: the number of the integration that last visited it
        self.mark = np.zeros((0, 0), np.int32)
        self.visits = 0
        k = math.ceil(self.truncation / self.cell_size)
        oy, ox = np.mgrid[-k : k + 1, -k : k + 1]
        disc = ox**2 + oy**2 <= (k + 0.5) ** 2
        self._offsets = (oy[disc].astype(np.int64), ox[disc].astype(np.int64))

    # ----------------------------------------------------------------- geometry
    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.sdf.shape[0]), int(self.sdf.shape[1]))

    @property
    def origin(self) -> tuple[float, float]:
        """World xy of the lower-left corner of cell (row 0, column 0)."""
        return (self.gx0 * self.cell_size, self.gy0 * self.cell_size)

    def ensure(self, xmin: float, ymin: float, xmax: float, ymax: float) -> None:
        """Grow (in whole tiles) so that the box [xmin, xmax] × [ymin, ymax] is inside the grid."""
        c, t = self.cell_size, self.tile
        gx_lo = math.floor(math.floor(xmin / c) / t) * t
        gy_lo = math.floor(math.floor(ymin / c) / t) * t
        gx_hi = (math.floor(math.floor(xmax / c) / t) + 1) * t
        gy_hi = (math.floor(math.floor(ymax / c) / t) + 1) * t
        rows, cols = self.shape
        if rows and cols:
            if (
                gx_lo >= self.gx0
                and gy_lo >= self.gy0
                and gx_hi <= self.gx0 + cols
                and gy_hi <= self.gy0 + rows
            ):
                return
            gx_lo = min(gx_lo, self.gx0)
            gy_lo = min(gy_lo, self.gy0)
            gx_hi = max(gx_hi, self.gx0 + cols)
            gy_hi = max(gy_hi, self.gy0 + rows)
        sdf = np.full((gy_hi - gy_lo, gx_hi - gx_lo), np.nan, np.float32)
        weight = np.zeros_like(sdf, np.float32)
        if rows and cols:
            r0, c0 = self.gy0 - gy_lo, self.gx0 - gx_lo
            sdf[r0 : r0 + rows, c0 : c0 + cols] = self.sdf
            weight[r0 : r0 + rows, c0 : c0 + cols] = self.weight
        self.sdf, self.weight, self.gx0, self.gy0 = sdf, weight, gx_lo, gy_lo
        self.mark = np.zeros(sdf.shape, np.int32)

    def known_bounds(self) -> tuple[float, float, float, float] | None:
        """World box (xmin, ymin, xmax, ymax) of the cells with weight > 0, or None."""
        rows = np.flatnonzero(self.weight.any(axis=1))
        cols = np.flatnonzero(self.weight.any(axis=0))
        if len(rows) == 0:
            return None
        c = self.cell_size
        return (
            (self.gx0 + cols[0]) * c,
            (self.gy0 + rows[0]) * c,
            (self.gx0 + cols[-1] + 1) * c,
            (self.gy0 + rows[-1] + 1) * c,
        )

    # ----------------------------------------------------------------- queries
    def sample(self, xy: F64) -> tuple[F64, NDArray[np.bool_]]:
        """Bilinear signed distance (metres) at (N, 2) points; valid where all 4 cells are known."""
        rows, cols = self.shape
        n = len(xy)
        value = np.zeros(n)
        ok = np.zeros(n, bool)
        if rows >= 2 and cols >= 2 and n:
            xy = np.ascontiguousarray(xy, np.float64)
            _bilinear(self.sdf, 1.0 / self.cell_size, self.gx0, self.gy0, xy, value, ok)
        return value, ok

    def weight_at(self, xy: F64) -> F64:
        """Integration weight of the cell containing each of the (N, 2) points (0 outside).
        That cell is one of the 4 `sample` interpolates: where its weight is 0, `sample` is not
        valid (one lookup instead of four rules a point out)."""
        out = np.zeros(len(xy))
        if self.weight.size and len(xy):
            xy = np.ascontiguousarray(xy, np.float64)
            _weights(self.weight, 1.0 / self.cell_size, self.gx0, self.gy0, xy, out)
        return out

    def gradient(self, xy: F64) -> tuple[F64, NDArray[np.bool_]]:
        """(N, 2) gradient of the signed distance (central differences, one cell apart)."""
        grad = np.zeros((len(xy), 2))
        ok = np.zeros(len(xy), bool)
        rows, cols = self.shape
        if rows >= 2 and cols >= 2 and len(xy):
            xy = np.ascontiguousarray(xy, np.float64)
            _gradients(
                self.sdf, 1.0 / self.cell_size, self.cell_size, self.gx0, self.gy0, xy, grad, ok
            )
        return grad, ok

    # ----------------------------------------------------------------- update
    def integrate(
        self,
        origin: F64,
        yaw: float,
        angle_min: float,
        angle_increment: float,
        ranges: F64,
        valid: NDArray[np.bool_],
    ) -> int:
        """Fuse one scan into this grid (see `integrate_scan`); returns the cells updated."""
        return integrate_scan([self], origin, yaw, angle_min, angle_increment, ranges, valid)


@njit(cache=True, nogil=True)
def bilinear_at(
    sdf: NDArray[np.float32], inv_cell: float, gx0: int, gy0: int, x: float, y: float
) -> tuple[float, bool]:
    """`TsdGrid.sample` at one point (compiled): the signed distance and whether the 4 cells
    around the point lie in the grid and are known (unknown cells hold NaN)."""
    rows, cols = sdf.shape
    u = x * inv_cell - 0.5 - gx0
    v = y * inv_cell - 0.5 - gy0
    if not (u >= 0.0 and v >= 0.0 and u < cols - 1 and v < rows - 1):  # NaN too
        return 0.0, False
    i = math.floor(u)
    j = math.floor(v)
    fu = u - i
    fv = v - j
    gu = 1 - fu
    s = (sdf[j, i] * gu + sdf[j, i + 1] * fu) * (1 - fv) + (
        sdf[j + 1, i] * gu + sdf[j + 1, i + 1] * fu
    ) * fv
    if math.isfinite(s):
        return s, True
    return 0.0, False


@njit(cache=True, nogil=True)
def weight_of_cell(
    weight: NDArray[np.float32], inv_cell: float, gx0: int, gy0: int, x: float, y: float
) -> float:
    """`TsdGrid.weight_at` at one point (compiled)."""
    rows, cols = weight.shape
    u = x * inv_cell
    v = y * inv_cell
    if not (abs(u) < 1e15 and abs(v) < 1e15):  # far off, or NaN: no integer cell index
        return 0.0
    i = math.floor(u) - gx0
    j = math.floor(v) - gy0
    if i < 0 or j < 0 or i >= cols or j >= rows:
        return 0.0
    return float(weight[j, i])


@njit(cache=True, nogil=True)
def _bilinear(
    sdf: NDArray[np.float32],
    inv_cell: float,
    gx0: int,
    gy0: int,
    xy: F64,
    value: F64,
    ok: NDArray[np.bool_],
) -> None:
    for k in range(len(xy)):
        value[k], ok[k] = bilinear_at(sdf, inv_cell, gx0, gy0, xy[k, 0], xy[k, 1])


@njit(cache=True, nogil=True)
def _weights(
    weight: NDArray[np.float32], inv_cell: float, gx0: int, gy0: int, xy: F64, out: F64
) -> None:
    for k in range(len(xy)):
        out[k] = weight_of_cell(weight, inv_cell, gx0, gy0, xy[k, 0], xy[k, 1])


@njit(cache=True, nogil=True)
def _gradients(
    sdf: NDArray[np.float32],
    inv_cell: float,
    h: float,
    gx0: int,
    gy0: int,
    xy: F64,
    grad: F64,
    ok: NDArray[np.bool_],
) -> None:
    for k in range(len(xy)):
        x, y = xy[k, 0], xy[k, 1]
        s0, k0 = bilinear_at(sdf, inv_cell, gx0, gy0, x + h, y)
        s1, k1 = bilinear_at(sdf, inv_cell, gx0, gy0, x - h, y)
        s2, k2 = bilinear_at(sdf, inv_cell, gx0, gy0, x, y + h)
        s3, k3 = bilinear_at(sdf, inv_cell, gx0, gy0, x, y - h)
        if k0 and k1 and k2 and k3:
            grad[k, 0] = (s0 - s1) / (2 * h)
            grad[k, 1] = (s2 - s3) / (2 * h)
            ok[k] = True


def integrate_scan(
    grids: Sequence[TsdGrid],
    origin: F64,
    yaw: float,
    angle_min: float,
    angle_increment: float,
    ranges: F64,
    valid: NDArray[np.bool_],
    *,
    max_segment: float = 0.5,
    perpendicular: bool = True,
) -> int:
    """Fuse one scan taken at sensor position ``origin`` (2,) and heading ``yaw`` (rad) into
    ``grids`` (same cell size and truncation; e.g. the two active submaps).

    Only the cells within the truncation radius of the measured points (and of the segments
    joining neighbouring returns less than ``max_segment`` apart) are visited, each once;
    each is back-projected into the scan (beam index from its polar angle), its projective
    distance ``r_beam − |c − o|`` truncated to ``truncation`` and averaged in when it lies at
    most ``truncation`` behind the surface (KinectFusion eq. 7–9; weights capped at
    ``max_weight`` so the map can follow change).

    With ``perpendicular`` (the default) the projective distance is multiplied by the cosine of
    the ray's incidence on the surface that the neighbouring returns span (the scan's own
    normal, as Cartographer's TSDF inserter can), and the observation weighs cos² instead of 1.
    Along a wall seen obliquely the projective distance overstates the distance to it by
    1/cos, so the band behind its face thins to ``truncation``·cos and the values of the other
    side of a thin wall, or of other views, show through it; the ray-cast model then meets
    the wall a few centimetres off, with its normal tilted along the wall, which in a corridor
    is the very direction that only a few returns observe.
    Returns the number of cells updated.
    """
    if not grids or not np.any(valid):
        return 0
    g0 = grids[0]
    ranges = np.ascontiguousarray(ranges, np.float64)
    valid = np.ascontiguousarray(valid, np.bool_)
    n = len(ranges)
    c = g0.cell_size
    tau = g0.truncation
    r_all = np.where(valid, ranges, 0.0)
    a_all = yaw + angle_min + angle_increment * np.arange(n)
    x_all = origin[0] + r_all * np.cos(a_all)
    y_all = origin[1] + r_all * np.sin(a_all)
    # neighbouring returns closer than max_segment lie on one surface: the band between them is
    # filled too, and cells between their beams get the linearly interpolated range
    seg = np.hypot(np.diff(x_all), np.diff(y_all))
    linked = valid[:-1] & valid[1:] & (seg <= max_segment)
    beams = np.flatnonzero(valid)
    px, py = x_all[beams], y_all[beams]
    fill = np.floor(np.where(linked, seg, 0.0) / c).astype(np.int64)
    if fill.sum():
        src = np.repeat(np.arange(n - 1), fill)
        start = np.concatenate([[0], np.cumsum(fill)[:-1]])
        frac = (np.arange(int(fill.sum())) - start[src] + 1) / (fill[src] + 1)
        px = np.concatenate([px, x_all[src] + frac * (x_all[src + 1] - x_all[src])])
        py = np.concatenate([py, y_all[src] + frac * (y_all[src + 1] - y_all[src])])
    box = (
        float(px.min()) - 2 * tau,
        float(py.min()) - 2 * tau,
        float(px.max()) + 2 * tau,
        float(py.max()) + 2 * tau,
    )
    for g in grids:
        g.ensure(*box)
    # the cells within the disc around each point, each once (the box above keeps every disc
    # inside the grid)
    g0.visits += 1
    oy, ox = g0._offsets
    size = len(px) * len(oy)
    cell_x = np.empty(size, np.int64)
    cell_y = np.empty(size, np.int64)
    d = np.empty(size, np.float32)
    wo = np.empty(size, np.float32)
    m = _observe_cells(
        g0.mark,
        g0.visits,
        g0.gx0,
        g0.gy0,
        c,
        tau,
        px,
        py,
        oy,
        ox,
        np.array([origin[0], origin[1], yaw + angle_min, 1.0 / angle_increment]),
        round(2 * math.pi / angle_increment),
        ranges,
        r_all,
        valid,
        linked,
        x_all - origin[0],
        y_all - origin[1],
        perpendicular,
        cell_x,
        cell_y,
        d,
        wo,
    )
    for g in grids:
        _fuse(g.sdf, g.weight, g.gx0, g.gy0, np.float32(g.max_weight), cell_x, cell_y, d, wo, m)
    return m


@njit(cache=True, nogil=True)
def _observe_cells(
    mark: NDArray[np.int32],
    visit: int,
    gx0: int,
    gy0: int,
    c: float,
    tau: float,
    px: F64,
    py: F64,
    off_y: NDArray[np.int64],
    off_x: NDArray[np.int64],
    geometry: F64,
    turn: int,
    ranges: F64,
    r_all: F64,
    valid: NDArray[np.bool_],
    linked: NDArray[np.bool_],
    xr: F64,
    yr: F64,
    perpendicular: bool,
    cell_x: NDArray[np.int64],
    cell_y: NDArray[np.int64],
    d: NDArray[np.float32],
    wo: NDArray[np.float32],
) -> int:
    """The observations of `integrate_scan`: every cell within the disc ``off_y``, ``off_x``
    around the points (``px``, ``py``), once (``mark`` holds ``visit`` for the cells done),
    back-projected into the scan (``geometry`` = sensor x, y, first beam's heading and
    1 / angle increment; ``turn`` beams make a full circle). ``r_all`` are the ranges with 0
    for invalid beams, ``linked`` whether neighbouring returns span a surface, ``xr``, ``yr``
    the returns relative to the sensor. The cells observed at most ``tau`` behind the surface
    go, with their truncated signed distance and observation weight, to the first rows of
    ``cell_x``, ``cell_y`` (global cell indices), ``d`` and ``wo``; returns how many."""
    n = len(ranges)
    ox, oy, a0, inv_inc = geometry[0], geometry[1], geometry[2], geometry[3]
    m = 0
    for k in range(len(px)):
        cx = math.floor(px[k] / c)
        cy = math.floor(py[k] / c)
        for q in range(len(off_y)):
            gx = cx + off_x[q]
            gy = cy + off_y[q]
            if mark[gy - gy0, gx - gx0] == visit:
                continue
            mark[gy - gy0, gx - gx0] = visit
            wx = (gx + 0.5) * c - ox
            wy = (gy + 0.5) * c - oy
            # polar angle from the first beam, in [0, 2π): the fractional beam index
            phi = ((math.atan2(wy, wx) - a0) % (2 * math.pi)) * inv_inc
            beam = int(np.rint(phi))
            # half a beam before the first one rounds to a full turn: that is beam 0; the cells
            # beyond the last beam (outside a field of view under 360°) are not in view
            if beam >= turn:
                beam -= turn
            in_view = beam < n
            if not in_view:
                beam = 0
            ok = valid[beam] and in_view
            r_cell = ranges[beam]
            lo = max(min(math.floor(phi), n - 2), 0)
            between = n >= 2 and linked[lo] and phi >= lo and phi <= lo + 1
            if between:
                t = min(max(phi - lo, 0.0), 1.0)
                r_cell = r_all[lo] * (1 - t) + r_all[lo + 1] * t
                ok = True
            if not ok:
                continue
            dist = math.hypot(wx, wy)
            sdf = r_cell - dist
            w_obs = 1.0
            if perpendicular:
                # the distance along the ray times the cosine of the incidence on the surface
                # the neighbouring returns span (the segment lo → lo + 1 between two linked
                # returns, else the chord of the beam's linked neighbours) is the distance
                # across the surface; a grazing return places its surface poorly and counts
                # with weight cos²
                rx = wx / max(dist, 1e-9)
                ry = wy / max(dist, 1e-9)
                if between:
                    tx, ty = xr[lo + 1] - xr[lo], yr[lo + 1] - yr[lo]
                else:
                    a = beam - 1 if beam >= 1 and linked[beam - 1] else beam
                    b = beam + 1 if beam < n - 1 and linked[beam] else beam
                    tx, ty = xr[b] - xr[a], yr[b] - yr[a]
                norm = math.hypot(tx, ty)
                cos = 1.0
                if norm > 0:
                    cos = max(abs(tx * ry - ty * rx) / max(norm, 1e-12), _MIN_INCIDENCE_COS)
                sdf = sdf * cos
                w_obs = cos * cos
            if not sdf >= -tau:
                continue
            cell_x[m] = gx
            cell_y[m] = gy
            d[m] = min(sdf, tau)
            wo[m] = w_obs
            m += 1
    return m


@njit(cache=True, nogil=True)
def _fuse(
    sdf: NDArray[np.float32],
    weight: NDArray[np.float32],
    gx0: int,
    gy0: int,
    max_weight: np.float32,
    cell_x: NDArray[np.int64],
    cell_y: NDArray[np.int64],
    d: NDArray[np.float32],
    wo: NDArray[np.float32],
    m: int,
) -> None:
    """Average the first ``m`` observations into the grid (KinectFusion eq. 7–9, weight cap)."""
    for k in range(m):
        r, q = cell_y[k] - gy0, cell_x[k] - gx0
        w_old = weight[r, q]
        w_new = w_old + wo[k]
        sdf[r, q] = (sdf[r, q] * w_old + d[k] * wo[k]) / w_new if w_old > 0 else d[k]
        weight[r, q] = min(w_new, max_weight)
