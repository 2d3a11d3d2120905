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
        self.mark = np.zeros((0, 0), np.int32)  # scratch for visiting each cell once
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
        if rows < 2 or cols < 2 or n == 0:
            return np.zeros(n), np.zeros(n, bool)
        inv = 1.0 / self.cell_size
        u = xy[:, 0] * inv - 0.5 - self.gx0
        v = xy[:, 1] * inv - 0.5 - self.gy0
        i = np.floor(u)
        j = np.floor(v)
        fu = u - i
        fv = v - j
        # as unsigned integers, negative (and NaN) cell indices are out of range too
        ii = i.astype(np.intp)
        jj = j.astype(np.intp)
        inside = (ii.view(np.uintp) < cols - 1) & (jj.view(np.uintp) < rows - 1)
        idx = np.where(inside, jj * cols + ii, 0)
        sdf = self.sdf.ravel()
        # unknown cells hold NaN: the interpolated value is finite only where all 4 are known
        gu = 1 - fu
        value = (sdf[idx] * gu + sdf[idx + 1] * fu) * (1 - fv) + (
            sdf[idx + cols] * gu + sdf[idx + cols + 1] * fu
        ) * fv
        ok = inside & np.isfinite(value)
        return np.where(ok, value, 0.0), ok

    def weight_at(self, xy: F64) -> F64:
        """Integration weight of the cell containing each of the (N, 2) points (0 outside).
        That cell is one of the 4 `sample` interpolates: where its weight is 0, `sample` is not
        valid (one lookup instead of four rules a point out)."""
        rows, cols = self.shape
        if rows == 0 or cols == 0 or len(xy) == 0:
            return np.zeros(len(xy))
        inv = 1.0 / self.cell_size
        i = np.floor(xy[:, 0] * inv).astype(np.intp) - self.gx0
        j = np.floor(xy[:, 1] * inv).astype(np.intp) - self.gy0
        inside = (i >= 0) & (j >= 0) & (i < cols) & (j < rows)
        weight = self.weight.ravel()[np.where(inside, j * cols + i, 0)]
        return np.where(inside, weight, 0.0).astype(np.float64)

    def gradient(self, xy: F64) -> tuple[F64, NDArray[np.bool_]]:
        """(N, 2) gradient of the signed distance (central differences, one cell apart)."""
        h = self.cell_size
        n = len(xy)
        offsets = np.array([[h, 0.0], [-h, 0.0], [0.0, h], [0.0, -h]])
        s, known = self.sample((xy[None, :, :] + offsets[:, None, :]).reshape(-1, 2))
        s = s.reshape(4, n)
        ok: NDArray[np.bool_] = np.all(known.reshape(4, n), axis=0)
        grad = np.column_stack([(s[0] - s[1]) / (2 * h), (s[2] - s[3]) / (2 * h)])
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


def _distinct(mark: NDArray[np.int32], flat: NDArray[np.intp]) -> NDArray[np.intp]:
    """``flat`` cell indices without repeats, in their order, using ``mark`` (the grid's scratch
    array, flattened) instead of a sort: every entry writes its position into its cell, and
    the one entry per cell that reads its own position back is kept."""
    order = np.arange(len(flat), dtype=np.int32)
    mark[flat] = order
    return flat[mark[flat] == order]


def _incidence_cos(
    x: F64,
    y: F64,
    linked: NDArray[np.bool_],
    lo: NDArray[np.int64],
    between: NDArray[np.bool_],
    beam: NDArray[np.int64],
    rx: F64,
    ry: F64,
) -> F64:
    """|cos| of the angle between each cell's ray (unit ``rx``, ``ry``) and the normal of the
    surface its beams span: the segment ``lo``→``lo + 1`` for cells between two linked returns,
    else the chord of the beam's linked neighbours (1 for an isolated return), at least
    ``_MIN_INCIDENCE_COS``. ``x``, ``y`` are the returns relative to the sensor."""
    n = len(x)
    dx, dy = np.diff(x), np.diff(y)
    # per beam: the chord from its previous to its next linked neighbour (or itself)
    prev = np.concatenate([[False], linked])
    nxt = np.concatenate([linked, [False]])
    i = np.arange(n)
    a = np.where(prev, i - 1, i)
    b = np.where(nxt, i + 1, i)
    cx, cy = x[b] - x[a], y[b] - y[a]
    tx = np.where(between, dx[lo], cx[beam])
    ty = np.where(between, dy[lo], cy[beam])
    norm = np.hypot(tx, ty)
    cos = np.abs(tx * ry - ty * rx) / np.maximum(norm, 1e-12)
    return np.where(norm > 0, np.maximum(cos, _MIN_INCIDENCE_COS), 1.0)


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
    # the cells within the disc around each point, each once: first the points' own cells,
    # then their discs (as flat offsets: the box above keeps every disc inside the grid)
    cols0 = g0.shape[1]
    mark = g0.mark.ravel()
    cell = (np.floor(py / c).astype(np.intp) - g0.gy0) * cols0 + (
        np.floor(px / c).astype(np.intp) - g0.gx0
    )
    oy, ox = g0._offsets
    flat0 = _distinct(mark, (_distinct(mark, cell)[:, None] + (oy * cols0 + ox)).ravel())
    gy, gx = np.divmod(flat0, cols0)
    gx += g0.gx0
    gy += g0.gy0
    wx = (gx + 0.5) * c - origin[0]
    wy = (gy + 0.5) * c - origin[1]
    # polar angle measured from the first beam, in [0, 2π): fractional beam index
    phi = np.mod(np.arctan2(wy, wx) - (yaw + angle_min), 2 * math.pi) * (1.0 / angle_increment)
    beam = np.rint(phi).astype(np.int64)
    # half a beam before the first one rounds to a full turn: that is beam 0; the cells beyond
    # the last beam (outside a field of view under 360°) are not in view
    turn = round(2 * math.pi / angle_increment)
    beam[beam >= turn] -= turn
    in_view = beam < n
    beam[~in_view] = 0
    ok = valid[beam] & in_view
    r_cell = ranges[beam]
    lo = np.minimum(np.floor(phi).astype(np.int64), n - 2)
    lo = np.maximum(lo, 0)
    between = linked[lo] & (phi >= lo) & (phi <= lo + 1)
    t = np.clip(phi - lo, 0.0, 1.0)
    r_cell = np.where(between, r_all[lo] * (1 - t) + r_all[lo + 1] * t, r_cell)
    ok |= between
    dist = np.hypot(wx, wy)
    sdf = r_cell - dist
    w_obs = np.ones(len(sdf))
    if perpendicular:
        # the distance along the ray times the cosine of the incidence on the surface the
        # neighbouring returns span is the distance across the surface; a grazing return places
        # its surface poorly and counts with weight cos²
        cos = _incidence_cos(
            x_all - origin[0],
            y_all - origin[1],
            linked,
            lo,
            between,
            beam,
            wx / np.maximum(dist, 1e-9),
            wy / np.maximum(dist, 1e-9),
        )
        sdf *= cos
        w_obs = cos * cos
    ok &= sdf >= -tau
    gx, gy = gx[ok], gy[ok]
    d = np.minimum(sdf[ok], tau).astype(np.float32)
    wo = w_obs[ok].astype(np.float32)
    for g in grids:
        flat = (gy - g.gy0) * g.shape[1] + (gx - g.gx0)
        S = g.sdf.ravel()
        W = g.weight.ravel()
        w_old = W[flat]
        w_new = w_old + wo
        S[flat] = np.where(w_old > 0, (S[flat] * w_old + d * wo) / w_new, d)
        W[flat] = np.minimum(w_new, g.max_weight)
    return len(d)
