"""The simulated building floor and a vectorised ray caster over its primitives.

Primitives are stored as arrays so that a chunk of rays is intersected with all of them at
once (numpy broadcasting, no Python loop over rays):

- vertical faces: 2D segments ``a → b`` with a z range (walls, box sides, soffits);
- horizontal rectangles: centre, half sizes, yaw and height (floor, ceilings, table and box tops);
- vertical cylinders: centre, radius and z range (pillars, table legs);
- people: vertical cylinders with a top cap whose centre moves with time.

Faces of material ``GLASS`` are part of the scene (its mesh, its truth) but no ray stops on
them: a glass or black panel from which a lidar gets no return.

Each chunk is first culled against the 2D bounding boxes of the primitives (the rays' reach
is bounded by the floor and the highest ceiling), so the cost grows with what is nearby.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.io.grids import OccupancyGrid

__all__ = ["GLASS", "MATERIAL_REFLECTIVITY", "Hits", "Scene", "building_floor"]

F64 = NDArray[np.float64]

# material id -> diffuse reflectivity (0..1): wall, floor, ceiling, wood, metal, concrete, person,
# glass (never hit: rays pass through it)
MATERIAL_REFLECTIVITY = np.array([0.80, 0.35, 0.90, 0.55, 0.30, 0.60, 0.45, 0.0])
WALL, FLOOR, CEILING, WOOD, METAL, CONCRETE, PERSON, GLASS = range(8)
_EPS = 1e-9
_T_MIN = 0.02  # rays start 2 cm in front of the sensor


@dataclass(frozen=True)
class Hits:
    """Result of a cast: range (inf where nothing was hit), unit normal facing the ray,
    material id, whether the hit is a person (a dynamic object) and the range to the static
    scene alone (what the ray would have hit without people)."""

    range: F64
    normal: F64
    material: NDArray[np.int64]
    dynamic: NDArray[np.bool_]
    static_range: F64

    @property
    def hit(self) -> NDArray[np.bool_]:
        return np.isfinite(self.range)


@dataclass(frozen=True)
class Scene:
    """Static primitives plus people moving along closed paths (see module docstring)."""

    wall_a: F64  # (S, 2)
    wall_b: F64  # (S, 2)
    wall_z: F64  # (S, 2) z0, z1
    wall_material: NDArray[np.int64]
    rect_center: F64  # (R, 2)
    rect_half: F64  # (R, 2)
    rect_yaw: F64  # (R,)
    rect_z: F64  # (R,)
    rect_material: NDArray[np.int64]
    cyl_center: F64  # (C, 2)
    cyl_radius: F64  # (C,)
    cyl_z: F64  # (C, 2)
    cyl_material: NDArray[np.int64]
    z_min: float = 0.0
    z_max: float = 6.0
    person_radius: float = 0.2
    person_height: float = 1.75
    people: Callable[[F64], F64] | None = None  # times (N,) -> (N, P, 2) centres

    # -- bounding boxes for culling ------------------------------------------------------
    def _boxes(self) -> tuple[F64, F64, F64]:
        walls = np.concatenate(
            [np.minimum(self.wall_a, self.wall_b), np.maximum(self.wall_a, self.wall_b)], axis=1
        )
        extent = np.abs(self.rect_half[:, :1] * np.cos(self.rect_yaw)[:, None]) + np.abs(
            self.rect_half[:, 1:] * np.sin(self.rect_yaw)[:, None]
        )
        extent_y = np.abs(self.rect_half[:, :1] * np.sin(self.rect_yaw)[:, None]) + np.abs(
            self.rect_half[:, 1:] * np.cos(self.rect_yaw)[:, None]
        )
        half = np.hstack([extent, extent_y])
        rects = np.concatenate([self.rect_center - half, self.rect_center + half], axis=1)
        r = self.cyl_radius[:, None]
        cyls = np.concatenate([self.cyl_center - r, self.cyl_center + r], axis=1)
        return walls, rects, cyls

    # -- ray casting ---------------------------------------------------------------------
    def cast(
        self,
        origins: F64,
        directions: F64,
        times: F64 | None = None,
        *,
        max_range: float = 100.0,
        with_people: bool = True,
        chunk: int = 4096,
    ) -> Hits:
        """First hit of each ray ``origins + t·directions`` (unit directions, world frame).

        ``times`` (N,) places the people; without them (or ``with_people=False``) only the
        static scene is hit. Rays longer than ``max_range`` report no hit (inf).
        """
        origins = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        directions = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        n = len(origins)
        out_t = np.full(n, np.inf)
        out_n = np.zeros((n, 3))
        out_m = np.full(n, -1, dtype=np.int64)
        out_d = np.zeros(n, dtype=bool)
        out_s = np.full(n, np.inf)
        boxes = self._boxes()
        people = with_people and self.people is not None and times is not None
        for start in range(0, n, chunk):
            sl = slice(start, min(n, start + chunk))
            o, d = origins[sl], directions[sl]
            t_best = np.full(len(o), max_range)
            normal = np.zeros((len(o), 3))
            material = np.full(len(o), -1, dtype=np.int64)
            dynamic = np.zeros(len(o), dtype=bool)
            select = self._cull(o, d, max_range, boxes)
            self._walls(o, d, select[0], t_best, normal, material)
            self._rects(o, d, select[1], t_best, normal, material)
            self._cylinders(o, d, select[2], t_best, normal, material)
            out_s[sl] = np.where(material >= 0, t_best, np.inf)
            if people:
                assert times is not None and self.people is not None
                centres = self.people(np.asarray(times, dtype=np.float64)[sl])
                self._people(o, d, centres, t_best, normal, material, dynamic)
            hit = material >= 0
            out_t[sl] = np.where(hit, t_best, np.inf)
            out_n[sl] = normal
            out_m[sl] = material
            out_d[sl] = dynamic & hit
        return Hits(out_t, out_n, out_m, out_d, out_s)

    def _cull(
        self, o: F64, d: F64, max_range: float, boxes: tuple[F64, F64, F64]
    ) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
        with np.errstate(divide="ignore", invalid="ignore"):
            t_floor = np.where(d[:, 2] < -_EPS, (self.z_min - o[:, 2]) / d[:, 2], np.inf)
            t_ceil = np.where(d[:, 2] > _EPS, (self.z_max - o[:, 2]) / d[:, 2], np.inf)
        reach = np.minimum(np.minimum(t_floor, t_ceil), max_range)
        ends = o[:, :2] + reach[:, None] * d[:, :2]
        lo = np.minimum(o[:, :2].min(axis=0), ends.min(axis=0)) - 1e-6
        hi = np.maximum(o[:, :2].max(axis=0), ends.max(axis=0)) + 1e-6
        picks = []
        for box in boxes:
            keep = (
                (box[:, 0] <= hi[0])
                & (box[:, 2] >= lo[0])
                & (box[:, 1] <= hi[1])
                & (box[:, 3] >= lo[1])
            )
            picks.append(np.flatnonzero(keep))
        return picks[0], picks[1], picks[2]

    @staticmethod
    def _take(
        t: F64, valid: NDArray[np.bool_], t_best: F64
    ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Rows improved by the nearest valid candidate column; returns (rows, columns)."""
        t = np.where(valid, t, np.inf)
        col = np.argmin(t, axis=1)
        rows = np.arange(len(t))
        best = t[rows, col]
        better = best < t_best
        t_best[better] = best[better]
        return rows[better], col[better]

    def _walls(
        self,
        o: F64,
        d: F64,
        idx: NDArray[np.intp],
        t_best: F64,
        normal: F64,
        material: NDArray[np.int64],
    ) -> None:
        if len(idx) == 0:
            return
        a, b = self.wall_a[idx], self.wall_b[idx]
        e = b - a  # (S, 2)
        w_x = a[None, :, 0] - o[:, None, 0]
        w_y = a[None, :, 1] - o[:, None, 1]
        dx, dy = d[:, None, 0], d[:, None, 1]
        denom = dx * e[None, :, 1] - dy * e[None, :, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / denom
            t = (w_x * e[None, :, 1] - w_y * e[None, :, 0]) * inv
            s = (w_x * dy - w_y * dx) * inv
        z = o[:, None, 2] + t * d[:, None, 2]
        zr = self.wall_z[idx]
        valid = (
            (self.wall_material[idx] != GLASS)[None, :]
            & (np.abs(denom) > _EPS)
            & (t > _T_MIN)
            & (s >= 0.0)
            & (s <= 1.0)
            & (z >= zr[None, :, 0])
            & (z <= zr[None, :, 1])
        )
        rows, col = self._take(t, valid, t_best)
        if len(rows) == 0:
            return
        seg = e[col]
        nrm = np.column_stack([seg[:, 1], -seg[:, 0], np.zeros(len(col))])
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        flip = np.einsum("ij,ij->i", nrm, d[rows]) > 0
        nrm[flip] *= -1.0
        normal[rows] = nrm
        material[rows] = self.wall_material[idx][col]

    def _rects(
        self,
        o: F64,
        d: F64,
        idx: NDArray[np.intp],
        t_best: F64,
        normal: F64,
        material: NDArray[np.int64],
    ) -> None:
        if len(idx) == 0:
            return
        c, h, yaw, zr = (
            self.rect_center[idx],
            self.rect_half[idx],
            self.rect_yaw[idx],
            self.rect_z[idx],
        )
        dz = d[:, None, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (zr[None, :] - o[:, None, 2]) / dz
        px = o[:, None, 0] + t * d[:, None, 0] - c[None, :, 0]
        py = o[:, None, 1] + t * d[:, None, 1] - c[None, :, 1]
        cy, sy = np.cos(yaw)[None, :], np.sin(yaw)[None, :]
        u = px * cy + py * sy
        v = -px * sy + py * cy
        valid = (
            (np.abs(dz) > _EPS)
            & (t > _T_MIN)
            & (np.abs(u) <= h[None, :, 0])
            & (np.abs(v) <= h[None, :, 1])
        )
        rows, col = self._take(t, valid, t_best)
        if len(rows) == 0:
            return
        nz = np.where(d[rows, 2] > 0, -1.0, 1.0)
        normal[rows] = np.column_stack([np.zeros(len(rows)), np.zeros(len(rows)), nz])
        material[rows] = self.rect_material[idx][col]

    @staticmethod
    def _circle(
        o: F64, d: F64, cx: F64, cy: F64, radius: F64 | float
    ) -> tuple[F64, NDArray[np.bool_]]:
        """Entry parameter of rays into vertical cylinders with centres (.., C) broadcast."""
        fx = o[:, None, 0] - cx
        fy = o[:, None, 1] - cy
        dx, dy = d[:, None, 0], d[:, None, 1]
        qa = dx * dx + dy * dy
        qb = fx * dx + fy * dy
        qc = fx * fx + fy * fy - np.asarray(radius) ** 2
        disc = qb * qb - qa * qc
        ok = (disc >= 0) & (qa > _EPS)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (-qb - np.sqrt(np.where(ok, disc, 0.0))) / qa
        return t, ok & (qc > 0)

    def _cylinders(
        self,
        o: F64,
        d: F64,
        idx: NDArray[np.intp],
        t_best: F64,
        normal: F64,
        material: NDArray[np.int64],
    ) -> None:
        if len(idx) == 0:
            return
        c, r, zr = self.cyl_center[idx], self.cyl_radius[idx], self.cyl_z[idx]
        t, ok = self._circle(o, d, c[None, :, 0], c[None, :, 1], r[None, :])
        z = o[:, None, 2] + t * d[:, None, 2]
        valid = ok & (t > _T_MIN) & (z >= zr[None, :, 0]) & (z <= zr[None, :, 1])
        rows, col = self._take(t, valid, t_best)
        if len(rows) == 0:
            return
        p = o[rows, :2] + t_best[rows, None] * d[rows, :2] - c[col]
        nrm = np.column_stack([p / r[col, None], np.zeros(len(rows))])
        normal[rows] = nrm
        material[rows] = self.cyl_material[idx][col]

    def _people(
        self,
        o: F64,
        d: F64,
        centres: F64,
        t_best: F64,
        normal: F64,
        material: NDArray[np.int64],
        dynamic: NDArray[np.bool_],
    ) -> None:
        if centres.shape[1] == 0:
            return
        cx, cy = centres[:, :, 0], centres[:, :, 1]
        t_side, ok = self._circle(o, d, cx, cy, self.person_radius)
        z = o[:, None, 2] + t_side * d[:, None, 2]
        side = ok & (t_side > _T_MIN) & (z >= self.z_min) & (z <= self.person_height)
        with np.errstate(divide="ignore", invalid="ignore"):
            t_top = (self.person_height - o[:, None, 2]) / d[:, None, 2] + np.zeros_like(cx)
        qx = o[:, None, 0] + t_top * d[:, None, 0] - cx
        qy = o[:, None, 1] + t_top * d[:, None, 1] - cy
        top = (
            (d[:, None, 2] < -_EPS)
            & (t_top > _T_MIN)
            & (qx * qx + qy * qy <= self.person_radius**2)
        )
        t = np.minimum(np.where(side, t_side, np.inf), np.where(top, t_top, np.inf))
        rows, col = self._take(t, side | top, t_best)
        if len(rows) == 0:
            return
        hit_top = top[rows, col] & (t_top[rows, col] <= t_best[rows] + 1e-12)
        p = o[rows, :2] + t_best[rows, None] * d[rows, :2] - centres[rows, col]
        nrm = np.column_stack([p / self.person_radius, np.zeros(len(rows))])
        nrm[hit_top] = (0.0, 0.0, 1.0)
        normal[rows] = nrm
        material[rows] = PERSON
        dynamic[rows] = True

    # -- the triangle mesh of the static scene -------------------------------------------
    def mesh(self, cylinder_segments: int = 48) -> tuple[F64, NDArray[np.int64]]:
        """(V, 3) vertices and (T, 3) triangles of every static surface (for gt_scene.ply)."""
        verts: list[F64] = []
        tris: list[NDArray[np.int64]] = []
        count = 0

        def quads(corners: F64) -> None:  # (Q, 4, 3) corners in order around the quad
            nonlocal count
            q = len(corners)
            verts.append(corners.reshape(-1, 3))
            base = count + 4 * np.arange(q)[:, None]
            tris.append(np.concatenate([base + np.array([0, 1, 2]), base + np.array([0, 2, 3])]))
            count += 4 * q

        a, b, z = self.wall_a, self.wall_b, self.wall_z
        quads(
            np.stack(
                [
                    np.column_stack([a, z[:, 0]]),
                    np.column_stack([b, z[:, 0]]),
                    np.column_stack([b, z[:, 1]]),
                    np.column_stack([a, z[:, 1]]),
                ],
                axis=1,
            )
        )
        cy, sy = np.cos(self.rect_yaw), np.sin(self.rect_yaw)
        corners = []
        for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            u, v = su * self.rect_half[:, 0], sv * self.rect_half[:, 1]
            corners.append(
                np.column_stack(
                    [
                        self.rect_center[:, 0] + u * cy - v * sy,
                        self.rect_center[:, 1] + u * sy + v * cy,
                        self.rect_z,
                    ]
                )
            )
        quads(np.stack(corners, axis=1))
        ang = np.linspace(0.0, 2.0 * np.pi, cylinder_segments + 1)
        ring = np.column_stack([np.cos(ang), np.sin(ang)])
        for c, r, (z0, z1) in zip(self.cyl_center, self.cyl_radius, self.cyl_z, strict=True):
            p = c + r * ring
            quads(
                np.stack(
                    [
                        np.column_stack([p[:-1], np.full(len(p) - 1, z0)]),
                        np.column_stack([p[1:], np.full(len(p) - 1, z0)]),
                        np.column_stack([p[1:], np.full(len(p) - 1, z1)]),
                        np.column_stack([p[:-1], np.full(len(p) - 1, z1)]),
                    ],
                    axis=1,
                )
            )
        return np.concatenate(verts), np.concatenate(tris).astype(np.int64)

    # -- truth for scoring maps ------------------------------------------------------------
    def surface_points(self, spacing: float = 0.02) -> F64:
        """(N, 3) points on every static surface, about ``spacing`` m apart (glass included):
        the true scene that 3D maps are scored against."""
        out: list[F64] = []
        for a, b, (z0, z1) in zip(self.wall_a, self.wall_b, self.wall_z, strict=True):
            u = np.linspace(0.0, 1.0, max(int(np.hypot(*(b - a)) / spacing), 1) + 1)
            z = np.linspace(z0, z1, max(int((z1 - z0) / spacing), 1) + 1)
            uu, zz = np.meshgrid(u, z)
            xy = a + uu.reshape(-1, 1) * (b - a)
            out.append(np.column_stack([xy, zz.reshape(-1)]))
        for c, h, yaw, z in zip(
            self.rect_center, self.rect_half, self.rect_yaw, self.rect_z, strict=True
        ):
            u = np.linspace(-h[0], h[0], max(int(2 * h[0] / spacing), 1) + 1)
            v = np.linspace(-h[1], h[1], max(int(2 * h[1] / spacing), 1) + 1)
            gu, gv = np.meshgrid(u, v)
            ru, rv = gu.reshape(-1), gv.reshape(-1)
            cy, sy = np.cos(yaw), np.sin(yaw)
            xy = c + np.column_stack([ru * cy - rv * sy, ru * sy + rv * cy])
            out.append(np.column_stack([xy, np.full(len(xy), z)]))
        for c, r, (z0, z1) in zip(self.cyl_center, self.cyl_radius, self.cyl_z, strict=True):
            ang = np.linspace(0.0, 2 * np.pi, max(int(2 * np.pi * r / spacing), 8), endpoint=False)
            z = np.linspace(z0, z1, max(int((z1 - z0) / spacing), 1) + 1)
            ga, gz = np.meshgrid(ang, z)
            aa = ga.reshape(-1)
            out.append(
                np.column_stack([c[0] + r * np.cos(aa), c[1] + r * np.sin(aa), gz.reshape(-1)])
            )
        return np.concatenate(out)

    def band_truth(
        self,
        lo: tuple[float, float],
        hi: tuple[float, float],
        resolution: float,
        z0: float,
        z1: float,
        seeds_xy: F64,
    ) -> OccupancyGrid:
        """The true 2D map of the robot's height band ``(z0, z1]`` over the rectangle ``lo`` …
        ``hi``: a cell is occupied where a static surface (glass too) lies in the band, free
        where it can be reached from a cell of ``seeds_xy`` (the walked path) without crossing
        an occupied cell, unknown elsewhere (behind walls, outside the building). Why: the
        navigation maps are scored against what a robot of that height could really do."""
        from scipy.ndimage import label

        origin = np.floor(np.asarray(lo, np.float64) / resolution) * resolution
        w, h = (
            np.ceil((np.asarray(hi, np.float64) - origin) / resolution).astype(int) + 1
        ).tolist()
        p = self.surface_points(spacing=resolution / 3)
        band = p[(p[:, 2] > z0) & (p[:, 2] <= z1)]
        # horizontal surfaces in the band are filled in full; vertical ones sampled above
        ij = np.floor((band[:, :2] - origin) / resolution).astype(np.int64)
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        occupied = np.zeros((h, w), bool)
        occupied[ij[ok, 1], ij[ok, 0]] = True
        labels, _ = label(~occupied)
        seeds = np.floor((np.asarray(seeds_xy, np.float64) - origin) / resolution).astype(np.int64)
        ok = (seeds[:, 0] >= 0) & (seeds[:, 0] < w) & (seeds[:, 1] >= 0) & (seeds[:, 1] < h)
        reach = np.unique(labels[seeds[ok, 1], seeds[ok, 0]])
        free = np.isin(labels, reach[reach > 0])
        data = np.full((h, w), -1, np.int8)
        data[free] = 0
        data[occupied] = 100
        return OccupancyGrid(data, float(resolution), (float(origin[0]), float(origin[1]), 0.0))


# ---------------------------------------------------------------------------------------
# The building: an office wing with a ring corridor around a core split by a cross
# corridor, rooms on both sides, and an atrium with a 6 m ceiling behind a slanted wall.
# ---------------------------------------------------------------------------------------

CEILING_Z = 2.8
ATRIUM_Z = 6.0


class _Builder:
    def __init__(self) -> None:
        self.walls: list[tuple[float, float, float, float, float, float, int]] = []
        self.rects: list[tuple[float, float, float, float, float, float, int]] = []
        self.cyls: list[tuple[float, float, float, float, float, int]] = []

    def wall(
        self,
        a: tuple[float, float],
        b: tuple[float, float],
        z0: float = 0.0,
        z1: float = CEILING_Z,
        material: int = WALL,
    ) -> None:
        self.walls.append((a[0], a[1], b[0], b[1], z0, z1, material))

    def polyline(self, points: list[tuple[float, float]], z1: float = CEILING_Z) -> None:
        for a, b in itertools.pairwise(points):
            self.wall(a, b, 0.0, z1)

    def rect(
        self,
        cx: float,
        cy: float,
        hx: float,
        hy: float,
        z: float,
        yaw: float = 0.0,
        material: int = WOOD,
    ) -> None:
        self.rects.append((cx, cy, hx, hy, yaw, z, material))

    def box(
        self,
        cx: float,
        cy: float,
        sx: float,
        sy: float,
        height: float,
        yaw: float = 0.0,
        material: int = WOOD,
        z0: float = 0.0,
    ) -> None:
        """A closed box standing on the floor (four sides and the top)."""
        c, s = np.cos(yaw), np.sin(yaw)
        hx, hy = sx / 2, sy / 2
        pts = [
            (cx + u * c - v * s, cy + u * s + v * c)
            for u, v in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))
        ]
        for i in range(4):
            self.wall(pts[i], pts[(i + 1) % 4], z0, z0 + height, material)
        self.rect(cx, cy, hx, hy, z0 + height, yaw, material)

    def table(self, cx: float, cy: float, sx: float, sy: float, yaw: float = 0.0) -> None:
        """A table: a 3 cm top at 0.72-0.75 m on four legs of 2.5 cm radius."""
        self.box(cx, cy, sx, sy, 0.03, yaw, WOOD, z0=0.72)
        self.rect(cx, cy, sx / 2, sy / 2, 0.72, yaw, WOOD)
        c, s = np.cos(yaw), np.sin(yaw)
        for u, v in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            lu, lv = u * (sx / 2 - 0.06), v * (sy / 2 - 0.06)
            self.cyls.append((cx + lu * c - lv * s, cy + lu * s + lv * c, 0.025, 0.0, 0.72, METAL))

    def pillar(self, cx: float, cy: float, radius: float, height: float) -> None:
        self.cyls.append((cx, cy, radius, 0.0, height, CONCRETE))


def _hard_cases(bld: _Builder) -> None:
    """What makes 2D maps from a 3D cloud go wrong, in the atrium (6 m ceiling) and at the
    south rooms' doors, in sight of the walks and clear of them: partitions that stop far below the ceiling (a beam
    passes over them), glass panels (no return: beams pass through), a railing of thin bars and
    open doors (a thin leaf standing in the room)."""
    # partitions: 2.2 m with a door opening (its leaf open 70°), 1.2 m and 1.8 m free-standing
    bld.wall((41.0, 4.5), (41.0, 7.0), 0.0, 2.2)
    bld.wall((41.0, 8.0), (41.0, 10.0), 0.0, 2.2)
    leaf = np.deg2rad(70.0)
    bld.box(41.0 + 0.45 * np.cos(leaf), 8.0 - 0.45 * np.sin(leaf), 0.9, 0.04, 2.0, yaw=-leaf)
    bld.wall((44.0, 14.5), (46.5, 14.5), 0.0, 1.2)
    bld.wall((33.0, 4.0), (33.0, 7.0), 0.0, 1.8)
    # glass panels: one in the atrium, one closing a north room's door
    bld.wall((31.0, 19.5), (33.5, 19.5), 0.0, 2.2, GLASS)
    bld.wall((5.5, 17.0), (6.5, 17.0), 0.0, 2.2, GLASS)
    # a railing: 2 cm bars every 0.15 m up to a 5 cm handrail at 0.95–1.0 m
    for x in np.arange(36.0, 40.0 + 1e-9, 0.15):
        bld.cyls.append((float(x), 17.0, 0.01, 0.0, 0.95, METAL))
    bld.box(38.0, 17.0, 4.0, 0.05, 0.05, material=METAL, z0=0.95)
    # open doors: leaves swung into the south rooms at 100° and 60°
    for hinge_x, angle in ((25.5, 100.0), (4.0, 60.0)):
        a = np.deg2rad(angle)
        bld.box(
            hinge_x - 0.45 * np.cos(a), 7.0 - 0.45 * np.sin(a), 0.9, 0.04, 2.0, yaw=a, material=WOOD
        )


def building_floor(
    people: Callable[[F64], F64] | None = None, *, hard_cases: bool = False
) -> Scene:
    """The fixed test building (≈48 × 24 m): see ``ROUTES`` in `motion` for the walks in it.
    ``hard_cases`` adds partitions, glass, a railing and open doors (`_hard_cases`); off, the
    building is the one every committed survey was made in."""
    bld = _Builder()
    if hard_cases:
        _hard_cases(bld)
    # outline: west x=0, south y=0, north y=24; the atrium's east wall is slanted (≈14°)
    bld.wall((0, 0), (30, 0))
    bld.wall((30, 0), (42, 0), 0.0, ATRIUM_Z)
    bld.wall((42, 0), (48, 24), 0.0, ATRIUM_Z)
    bld.wall((48, 24), (30, 24), 0.0, ATRIUM_Z)
    bld.wall((30, 24), (0, 24))
    bld.wall((0, 24), (0, 0))
    # atrium boundary x=30: rooms' east walls full height, soffit over the corridors
    bld.wall((30, 0), (30, 7), 0.0, ATRIUM_Z)
    bld.wall((30, 7), (30, 17), CEILING_Z, ATRIUM_Z, WALL)
    bld.wall((30, 17), (30, 24), 0.0, ATRIUM_Z)
    # south rooms (y 0..7), doors 1 m wide onto the south corridor (y 7..9.4)
    bld.polyline([(0, 7), (4, 7)])
    bld.polyline([(5, 7), (14, 7)])
    bld.polyline([(15, 7), (24.5, 7)])
    bld.polyline([(25.5, 7), (30, 7)])
    bld.wall((10, 0), (10, 7))
    bld.wall((20, 0), (20, 7))
    # north rooms (y 17..24), doors onto the north corridor (y 14.6..17); a slanted partition
    bld.polyline([(0, 17), (5.5, 17)])
    bld.polyline([(6.5, 17), (15.5, 17)])
    bld.polyline([(16.5, 17), (24, 17)])
    bld.polyline([(25, 17), (30, 17)])
    bld.wall((11, 17), (11, 24))
    bld.wall((20, 17), (22.5, 24))
    # core blocks (y 9.4..14.6) west x 4..14 and east x 16..26 with a cross corridor between
    for x0, x1 in ((4.0, 14.0), (16.0, 26.0)):
        bld.polyline([(x0, 9.4), (x1, 9.4), (x1, 14.6), (x0, 14.6), (x0, 9.4)])
    # ceilings and floor
    bld.rect(24.0, 12.0, 24.0, 12.0, 0.0, material=FLOOR)
    bld.rect(15.0, 12.0, 15.0, 12.0, CEILING_Z, material=CEILING)
    bld.rect(39.0, 12.0, 9.0, 12.0, ATRIUM_Z, material=CEILING)
    # pillars: round ones in the atrium, square ones in the west hall
    for px, py in ((34.0, 5.0), (34.0, 12.0), (34.0, 19.0), (39.5, 8.5), (39.5, 15.5)):
        bld.pillar(px, py, 0.3, ATRIUM_Z)
    bld.box(2.0, 11.0, 0.5, 0.5, CEILING_Z, material=CONCRETE)
    bld.box(2.0, 13.0, 0.5, 0.5, CEILING_Z, material=CONCRETE)
    # furniture in the atrium: tables, a rotated table, crates, a tall cabinet
    bld.table(37.0, 3.0, 1.6, 0.8)
    bld.table(43.0, 12.0, 1.8, 0.9, yaw=np.deg2rad(30))
    bld.table(37.0, 21.5, 1.2, 1.2, yaw=np.deg2rad(-15))
    bld.box(42.5, 3.0, 0.6, 0.6, 0.6, material=WOOD)
    bld.box(43.3, 3.1, 0.6, 0.6, 1.0, yaw=np.deg2rad(10), material=WOOD)
    bld.box(44.5, 20.5, 0.5, 1.2, 1.9, yaw=np.deg2rad(-14), material=METAL)
    # rooms: desks, cabinets, boxes
    bld.table(5.0, 3.0, 1.6, 0.8)
    bld.box(1.0, 5.5, 0.5, 1.2, 2.0, material=METAL)
    bld.table(15.0, 3.5, 1.6, 0.8, yaw=np.deg2rad(90))
    bld.box(18.5, 1.0, 1.0, 0.6, 0.8)
    bld.table(25.0, 2.5, 2.4, 1.0)
    bld.box(28.8, 5.5, 0.6, 1.0, 2.0, material=METAL)
    bld.table(5.0, 21.0, 1.6, 0.8, yaw=np.deg2rad(20))
    bld.box(9.5, 23.2, 1.2, 0.5, 2.0, material=METAL)
    bld.table(15.0, 21.0, 2.0, 1.0)
    bld.box(13.0, 18.0, 0.6, 0.6, 0.6)
    bld.table(26.0, 21.0, 1.6, 0.8, yaw=np.deg2rad(-10))
    bld.box(28.9, 23.0, 0.8, 0.6, 1.5, material=METAL)
    # a low cabinet in the corridor niche and a box in the west hall
    bld.box(20.0, 9.1, 1.2, 0.4, 1.0, material=METAL)
    bld.box(0.4, 15.5, 0.5, 0.5, 0.7)

    w = np.asarray(bld.walls, dtype=np.float64)
    r = np.asarray(bld.rects, dtype=np.float64)
    c = np.asarray(bld.cyls, dtype=np.float64)
    return Scene(
        wall_a=w[:, 0:2].copy(),
        wall_b=w[:, 2:4].copy(),
        wall_z=w[:, 4:6].copy(),
        wall_material=w[:, 6].astype(np.int64),
        rect_center=r[:, 0:2].copy(),
        rect_half=r[:, 2:4].copy(),
        rect_yaw=r[:, 4].copy(),
        rect_z=r[:, 5].copy(),
        rect_material=r[:, 6].astype(np.int64),
        cyl_center=c[:, 0:2].copy(),
        cyl_radius=c[:, 2].copy(),
        cyl_z=c[:, 3:5].copy(),
        cyl_material=c[:, 5].astype(np.int64),
        z_min=0.0,
        z_max=ATRIUM_Z,
        people=people,
    )
