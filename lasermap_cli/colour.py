"""Colour for a laser cloud from a camera (paper 001, §4: RGB data fused with the LIDAR points).

A point takes its colour from the images taken near its own time (``window``): the camera's
pose at each image's stamp is the trajectory's base pose times the camera extrinsic,
``T_map_optical(t) = T_map_base(t) · T_base_optical``. Each image

1. projects the cloud, thinned to ``occluder_voxel``, through the pinhole and its lens model
   (plumb-bob / rational polynomial, or equidistant) into a z-buffer of ``zbuffer_px``-pixel
   cells (nearest depth per cell; an empty cell takes its 3×3 neighbourhood's nearest, so a
   sparse near surface still hides what lies behind it);
2. projects the points of the window; a point deeper than its cell's z-buffer by more than
   ``occlusion_margin + occlusion_fraction · depth`` lies behind a nearer surface and takes
   nothing from this image;
3. offers its pixel's colour with the weight ``w = cos(incidence) / depth² · (1 − ½|Δt|/window)``:
   head-on, near and recent views see the surface sharpest. The incidence comes from the
   z-buffer's own surface (its neighbouring cells' back-projected points).

Each point keeps its ``views`` heaviest offers and blends them by weight; a point no image
offered anything keeps no colour (``views == 0``). Memory is O(points · views), images are
streamed (`Colourizer.add`). The transform and projection of both passes are one compiled
loop (`_transform_project`, checked against `LensModel.project`), the test and the offers
another (`_offer`, on the points kept in time order so that a window is one slice), and the
occluders near the camera come from a 2 m cube index, gathered again only when the camera has
moved 1 m: at the paper's scanner density that took an image from 144 to 8 ms of CPU
(`tests/benchmarks/bench_colour.py`, a loaded 2-core machine).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from lasermap_cli.errors import LogError
from lasermap_cli.geometry.se3 import invert
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.images import CameraInfo, ColourImage

__all__ = ["ColourParams", "ColourResult", "Colourizer", "LensModel", "colourize"]

F64 = NDArray[np.float64]
_RADIAL = ("plumb_bob", "rational_polynomial")
_FISHEYE = ("equidistant",)
_BLOCK = 2.0  # m: cube size of the occluders' spatial index
_REUSE = 1.0  # m: the camera moves this far before its occluders are gathered again


@dataclass(frozen=True)
class ColourParams:
    """Parameters of `Colourizer` (see the module docstring)."""

    window: float = 1.0  # s: images this near a point's time may colour it
    views: int = 3  # heaviest views blended per point
    min_depth: float = 0.2  # m: nearer points are not coloured (and do not occlude)
    max_depth: float = 10.0  # m: a camera's colour farther away is too coarse to trust
    zbuffer_px: int = 4  # z-buffer cell size, image pixels (a sparse cloud needs coarse cells)
    occlusion_margin: float = 0.10  # m
    occlusion_fraction: float = 0.05  # of the depth: the z-buffer cell's own depth spread
    occluder_voxel: float = 0.05  # m: the cloud thinned to this builds the z-buffers
    min_incidence_cos: float = 0.05  # views more grazing than this (cos) offer nothing
    time_offset: float = 0.0  # s added to the image stamps (camera clock → log clock)


@dataclass(frozen=True)
class ColourResult:
    """Per point: ``rgb`` (N, 3) uint8 (0 where none), ``views`` (N,) uint8 images blended;
    ``images`` used, ``offered`` point-views in a frustum, ``occluded`` of them hidden."""

    rgb: NDArray[np.uint8]
    views: NDArray[np.uint8]
    images: int
    offered: int
    occluded: int

    @property
    def coloured(self) -> NDArray[np.bool_]:
        return self.views > 0


class LensModel:
    """A camera's projection ``p_optical → (u, v)`` with its lens distortion (ROS CameraInfo).

    Distortion is only trusted inside the image's own undistorted extent (``r²`` of its
    corners, with a margin): beyond it the polynomial folds back and far-off points would land
    on the image."""

    def __init__(self, info: CameraInfo) -> None:
        model = info.distortion_model
        if info.distorted and model not in _RADIAL + _FISHEYE:
            raise LogError(
                f"CameraInfo of {info.frame_id!r}: distortion model {model!r} is not supported "
                f"({', '.join(_RADIAL + _FISHEYE)})"
            )
        self.info = info
        self.width, self.height = int(info.width), int(info.height)
        self.K = np.asarray(info.K, dtype=np.float64)
        self.model = model if info.distorted else "none"
        self.D = tuple([*info.D, *([0.0] * 8)][:8])
        corners_u = np.array([0.0, info.width - 1.0, 0.0, info.width - 1.0])
        corners_v = np.array([0.0, 0.0, info.height - 1.0, info.height - 1.0])
        x, y = self._normalised(corners_u, corners_v)
        self.r2_limit = float(np.max(x * x + y * y)) * 1.5
        self.code = {"none": 0, "equidistant": 2}.get(self.model, 1)
        K = self.K
        head = [K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1], self.r2_limit, self.width]
        self.packed = np.array([*head, self.height, *self.D], dtype=np.float64)

    def transform_project(
        self, T_optical_map: F64, points: F64, z_min: float, z_max: float
    ) -> tuple[F64, F64, F64, NDArray[np.bool_]]:
        """(u, v, z) of map points seen from ``T_optical_map`` and whether each lands on the
        image within ``z_min…z_max`` (compiled; `project` is its NumPy reference)."""
        return _transform_project(
            np.ascontiguousarray(points, dtype=np.float64),
            np.ascontiguousarray(T_optical_map, dtype=np.float64),
            self.packed,
            self.code,
            z_min,
            z_max,
        )

    def _normalised(self, u: F64, v: F64) -> tuple[F64, F64]:
        """Undistorted normalised coordinates of pixels (for the validity limit only)."""
        K = self.K
        y_d = (v - K[1, 2]) / K[1, 1]
        x_d = (u - K[0, 2] - K[0, 1] * y_d) / K[0, 0]
        if self.model in _RADIAL:
            from lasermap_cli.depth2scan import undistort_normalized

            return undistort_normalized(x_d, y_d, self.D, self.model)
        if self.model in _FISHEYE:
            theta_d = np.hypot(x_d, y_d)
            theta = theta_d.copy()
            k1, k2, k3, k4 = self.D[:4]
            for _ in range(20):  # θ_d = θ(1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸), Newton-free fixed point
                t2 = theta * theta
                theta = theta_d / (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
            scale = np.where(theta_d > 0, np.tan(theta) / np.maximum(theta_d, 1e-12), 1.0)
            return x_d * scale, y_d * scale
        return x_d, y_d

    def project(self, p: F64) -> tuple[F64, F64, NDArray[np.bool_]]:
        """(u, v) pixel coordinates of optical-frame points ``p`` (N, 3), and whether each is
        in front of the camera, inside the lens model's valid extent and on the image."""
        z = p[:, 2]
        front = z > 1e-6
        zs = np.where(front, z, 1.0)
        x, y = p[:, 0] / zs, p[:, 1] / zs
        r2 = x * x + y * y
        ok = front & (r2 <= self.r2_limit)
        k1, k2, p1, p2, k3, k4, k5, k6 = self.D
        if self.model in _RADIAL:
            g = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
            xd = x * g + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            yd = y * g + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        elif self.model in _FISHEYE:
            r = np.sqrt(r2)
            theta = np.arctan(r)
            t2 = theta * theta
            c1, c2, c3, c4 = self.D[:4]
            theta_d = theta * (1 + t2 * (c1 + t2 * (c2 + t2 * (c3 + t2 * c4))))
            scale = np.where(r > 1e-12, theta_d / np.maximum(r, 1e-12), 1.0)
            xd, yd = x * scale, y * scale
        else:
            xd, yd = x, y
        K = self.K
        u = K[0, 0] * xd + K[0, 1] * yd + K[0, 2]
        v = K[1, 1] * yd + K[1, 2]
        ok &= (u > -0.5) & (u < self.width - 0.5) & (v > -0.5) & (v < self.height - 0.5)
        return u, v, ok


@njit(cache=True, nogil=True)
def _transform_project(
    points: F64,
    T: F64,
    lens: F64,
    model: int,
    z_min: float,
    z_max: float,
) -> tuple[F64, F64, F64, NDArray[np.bool_]]:
    """`LensModel.project` of ``T · p`` in one pass (the hot loop of `Colourizer.add`);
    ``lens`` = fx, fy, cx, cy, skew, r²-limit, width, height, D[8]; ``model`` 0 none, 1
    radial, 2 equidistant; also ``z_min ≤ z ≤ z_max``."""
    n = points.shape[0]
    u = np.empty(n)
    v = np.empty(n)
    z = np.empty(n)
    ok = np.zeros(n, dtype=np.bool_)
    fx, fy, cx, cy, skew, r2_limit, width, height = lens[:8]
    k1, k2, p1, p2, k3, k4, k5, k6 = lens[8:16]
    for i in range(n):
        x0, y0, z0 = points[i, 0], points[i, 1], points[i, 2]
        pz = T[2, 0] * x0 + T[2, 1] * y0 + T[2, 2] * z0 + T[2, 3]
        z[i] = pz
        if not (pz >= z_min and pz <= z_max and pz > 1e-6):
            continue
        x = (T[0, 0] * x0 + T[0, 1] * y0 + T[0, 2] * z0 + T[0, 3]) / pz
        y = (T[1, 0] * x0 + T[1, 1] * y0 + T[1, 2] * z0 + T[1, 3]) / pz
        r2 = x * x + y * y
        if r2 > r2_limit:
            continue
        if model == 1:
            g = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
            xd = x * g + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            yd = y * g + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        elif model == 2:
            r = np.sqrt(r2)
            scale = 1.0
            if r > 1e-12:
                th = np.arctan(r)
                t2 = th * th
                scale = th * (1 + t2 * (k1 + t2 * (k2 + t2 * (p1 + t2 * p2)))) / r
            xd, yd = x * scale, y * scale
        else:
            xd, yd = x, y
        uu = fx * xd + skew * yd + cx
        vv = fy * yd + cy
        u[i] = uu
        v[i] = vv
        ok[i] = uu > -0.5 and uu < width - 0.5 and vv > -0.5 and vv < height - 0.5
    return u, v, z, ok


@njit(cache=True, nogil=True)
def _offer(
    u: F64,
    v: F64,
    z: F64,
    ok: NDArray[np.bool_],
    dt: F64,
    buf: NDArray[np.float32],
    cos_cell: NDArray[np.float32],
    rgb: NDArray[np.uint8],
    weights: NDArray[np.float32],
    colours: NDArray[np.uint8],
    scalars: F64,
) -> tuple[int, int, int]:
    """Steps 2–3 of the module docstring for the window's points (row i of ``weights`` and
    ``colours`` is point i of the window); ``scalars`` = cell px, window, margin, fraction,
    min cos. Returns (offered, occluded, taken)."""
    cell, window, margin, fraction, min_cos = (
        scalars[0],
        scalars[1],
        scalars[2],
        scalars[3],
        scalars[4],
    )
    h, w = buf.shape
    height, width = rgb.shape[0], rgb.shape[1]
    k = weights.shape[1]
    offered = occluded = taken = 0
    for i in range(u.size):
        if not ok[i]:
            continue
        pu = min(max(int(np.rint(u[i])), 0), width - 1)
        pv = min(max(int(np.rint(v[i])), 0), height - 1)
        cu = min(pu // int(cell), w - 1)
        cv = min(pv // int(cell), h - 1)
        offered += 1
        if z[i] > buf[cv, cu] + margin + fraction * z[i]:
            occluded += 1
            continue
        cos = cos_cell[cv, cu]
        if cos < min_cos:
            continue
        weight = cos / max(z[i], 0.5) ** 2 * (1.0 - 0.5 * min(dt[i] / window, 1.0))
        slot = 0
        for j in range(1, k):
            if weights[i, j] < weights[i, slot]:
                slot = j
        if weight > weights[i, slot]:
            weights[i, slot] = weight
            for c in range(3):
                colours[i, slot, c] = rgb[pv, pu, c]
            taken += 1
    return offered, occluded, taken


@njit(cache=True, nogil=True)
def _zbuffer(
    cu: NDArray[np.int64], cv: NDArray[np.int64], z: NDArray[np.float32], h: int, w: int
) -> NDArray[np.float32]:
    """Nearest depth per cell; an empty cell takes the nearest of its 3×3 neighbourhood."""
    buf = np.full((h, w), np.inf, dtype=np.float32)
    for i in range(z.size):
        if z[i] < buf[cv[i], cu[i]]:
            buf[cv[i], cu[i]] = z[i]
    out = buf.copy()
    for r in range(h):
        for c in range(w):
            if buf[r, c] == np.inf:
                best = np.float32(np.inf)
                for dr in range(-1, 2):
                    for dc in range(-1, 2):
                        rr, cc = r + dr, c + dc
                        if 0 <= rr < h and 0 <= cc < w and buf[rr, cc] < best:
                            best = buf[rr, cc]
                out[r, c] = best
    return out


def _incidence(buf: NDArray[np.float32], rays: F64) -> NDArray[np.float32]:
    """cos(incidence) per z-buffer cell from its neighbours' back-projected points (0.5 where
    the neighbourhood is incomplete: an unknown surface is neither head-on nor grazing)."""
    h, w = buf.shape
    out = np.full((h, w), 0.5, dtype=np.float32)
    if h < 3 or w < 3:
        return out
    with np.errstate(invalid="ignore"):  # empty cells: inf · 0 and inf − inf, NaN, left at 0.5
        P = buf[:, :, None].astype(np.float64) * rays.reshape(h, w, 3)
        du = P[1:-1, 2:] - P[1:-1, :-2]
        dv = P[2:, 1:-1] - P[:-2, 1:-1]
        n = np.cross(du, dv)
        c = P[1:-1, 1:-1]
        cos = np.abs(np.einsum("ijk,ijk->ij", n, c)) / (
            np.linalg.norm(n, axis=2) * np.linalg.norm(c, axis=2)
        )
    good = np.isfinite(cos)
    inner = out[1:-1, 1:-1]
    inner[good] = cos[good]
    return out


class _Blocks:
    """Points bucketed in cubes of ``size`` m (sorted by cube), so that the points near a
    camera are a few contiguous slices: a ball query per image without a tree's Python lists."""

    def __init__(self, xyz: F64, size: float) -> None:
        self.size = size
        keys = _cube_keys(xyz, size)
        order = np.argsort(keys, kind="stable")
        keys = keys[order]
        self.xyz = xyz[order]
        new = np.ones(len(keys), dtype=bool)
        new[1:] = keys[1:] != keys[:-1]
        self.starts = np.flatnonzero(new)
        self.ends = np.append(self.starts[1:], len(keys))
        self.centres = (np.floor(self.xyz[self.starts] / size) + 0.5) * size

    def near(self, centre: F64, radius: float) -> F64:
        """The points of the cubes that reach within ``radius`` of ``centre``."""
        reach = radius + self.size * math.sqrt(3.0) / 2.0
        hit = np.flatnonzero(np.sum((self.centres - centre) ** 2, axis=1) <= reach * reach)
        if len(hit) == 0:
            return self.xyz[:0]
        lengths = self.ends[hit] - self.starts[hit]
        offsets = np.repeat(self.starts[hit] - np.cumsum(lengths) + lengths, lengths)
        return self.xyz[offsets + np.arange(int(lengths.sum()))]


def _cube_keys(xyz: F64, size: float) -> NDArray[np.int64]:
    """One int64 per point naming its ``size`` cube (1-D keys sort 10× faster than rows)."""
    cells = np.floor(xyz / size).astype(np.int64)
    cells -= cells.min(axis=0)
    extent = cells.max(axis=0) + 1
    return (cells[:, 0] * extent[1] + cells[:, 1]) * extent[2] + cells[:, 2]


def _thin(xyz: F64, voxel: float) -> F64:
    """One point per ``voxel`` cube (the first), the occluders of the z-buffers."""
    if voxel <= 0 or len(xyz) == 0:
        return xyz
    _, first = np.unique(_cube_keys(xyz, voxel), return_index=True)
    return xyz[np.sort(first)]


class Colourizer:
    """Colours one cloud from a stream of images of one camera (see the module docstring).

    ``xyz`` (N, 3) map-frame points with their times ``time`` (N,) (log seconds);
    ``T_base_optical`` the camera's optical frame in the trajectory's base frame."""

    def __init__(
        self,
        xyz: F64,
        time: F64,
        camera: CameraInfo,
        T_base_optical: F64,
        trajectory: Trajectory,
        params: ColourParams | None = None,
    ) -> None:
        self.params = p = params or ColourParams()
        if p.views < 1 or p.window <= 0 or p.zbuffer_px < 1:
            raise ValueError("views ≥ 1, window > 0 and zbuffer_px ≥ 1 are needed")
        self.xyz = np.asarray(xyz, dtype=np.float64)
        self.time = np.asarray(time, dtype=np.float64)
        if self.time.shape != (len(self.xyz),):
            raise ValueError("one time per point is needed")
        self.order = np.argsort(self.time, kind="stable")
        self.sorted_time = self.time[self.order]
        self.sorted_xyz = np.ascontiguousarray(self.xyz[self.order])  # windows: contiguous
        self.lens = LensModel(camera)
        self.T_base_optical = np.asarray(T_base_optical, dtype=np.float64)
        self.trajectory = trajectory
        occluders = _thin(self.xyz, p.occluder_voxel)
        self.occluders = occluders
        self.blocks = _Blocks(occluders, _BLOCK) if len(occluders) else None
        self._near_centre: F64 | None = None
        self._near = occluders[:0]
        self.h = -(-self.lens.height // p.zbuffer_px)
        self.w = -(-self.lens.width // p.zbuffer_px)
        self.cell_rays = self._cell_rays()
        n = len(self.xyz)
        self.weights = np.zeros((n, p.views), dtype=np.float32)
        self.colours = np.zeros((n, p.views, 3), dtype=np.uint8)
        self.images = self.offered = self.occluded = 0

    def _cell_rays(self) -> F64:
        """The ray (``z = 1``) through each z-buffer cell's centre."""
        s = self.params.zbuffer_px
        v, u = np.mgrid[0 : self.h, 0 : self.w].astype(np.float64)
        x, y = self.lens._normalised((u.ravel() + 0.5) * s - 0.5, (v.ravel() + 0.5) * s - 0.5)
        return np.column_stack([x, y, np.ones_like(x)])

    def _occluders_near(self, centre: F64) -> F64:
        """The occluders within ``max_depth`` of ``centre``, gathered with a margin and kept
        while the camera stays inside it (consecutive images share them)."""
        assert self.blocks is not None
        if self._near_centre is None or np.linalg.norm(centre - self._near_centre) > _REUSE:
            self._near = self.blocks.near(centre, self.params.max_depth + _REUSE)
            self._near_centre = centre.copy()
        return self._near

    def _pose(self, stamp: float) -> F64:
        """``T_map_base(stamp)`` from the two poses around it (a whole-trajectory Slerp per
        image cost 7 ms)."""
        times = self.trajectory.times
        i = int(np.clip(np.searchsorted(times, stamp), 1, max(len(times) - 1, 1)))
        lo = max(i - 1, 0)
        local = Trajectory(
            times[lo : i + 1],
            self.trajectory.rotations[lo : i + 1],
            self.trajectory.translations[lo : i + 1],
        )
        return local.interpolate_matrices(np.array([stamp]))[0]

    def _cells(self, u: F64, v: F64) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        s = self.params.zbuffer_px
        cu = np.clip(np.rint(u).astype(np.int64) // s, 0, self.w - 1)
        cv = np.clip(np.rint(v).astype(np.int64) // s, 0, self.h - 1)
        return cu, cv

    def add(self, image: ColourImage) -> int:
        """Offer ``image``'s colours to the points near its time; how many kept the offer."""
        p = self.params
        stamp = image.stamp + p.time_offset
        if image.shape != (self.lens.height, self.lens.width):
            raise LogError(
                f"image at {image.stamp:.3f} s is {image.shape[1]}×{image.shape[0]}, its "
                f"CameraInfo {self.lens.width}×{self.lens.height}"
            )
        if not (self.trajectory.start <= stamp <= self.trajectory.end) or self.blocks is None:
            return 0
        T_map_optical = self._pose(stamp) @ self.T_base_optical
        T_optical_map = invert(T_map_optical)
        # z-buffer of the thinned cloud around the camera
        near = self._occluders_near(T_map_optical[:3, 3])
        u, v, z, ok = self.lens.transform_project(T_optical_map, near, p.min_depth, np.inf)
        cu, cv = self._cells(u[ok], v[ok])
        buf = _zbuffer(cu, cv, z[ok].astype(np.float32), self.h, self.w)
        cos_cell = _incidence(buf, self.cell_rays)
        # the points of the window
        lo, hi = np.searchsorted(self.sorted_time, [stamp - p.window, stamp + p.window])
        if hi <= lo:
            return 0
        u, v, z, ok = self.lens.transform_project(
            T_optical_map, self.sorted_xyz[lo:hi], p.min_depth, p.max_depth
        )
        scalars = np.array(
            [p.zbuffer_px, p.window, p.occlusion_margin, p.occlusion_fraction, p.min_incidence_cos]
        )
        offered, occluded, taken = _offer(
            u,
            v,
            z,
            ok,
            np.abs(self.sorted_time[lo:hi] - stamp),
            buf,
            cos_cell,
            np.ascontiguousarray(image.rgb),
            self.weights[lo:hi],
            self.colours[lo:hi],
            scalars,
        )
        self.images += 1
        self.offered += offered
        self.occluded += occluded
        return int(taken)

    def result(self) -> ColourResult:
        """Each point's blend of its kept views."""
        W = np.empty_like(self.weights, dtype=np.float64)
        W[self.order] = self.weights  # kept in time order: back to the cloud's
        colours = np.empty_like(self.colours)
        colours[self.order] = self.colours
        total = W.sum(axis=1)
        blended = np.einsum("nk,nkc->nc", W, colours.astype(np.float64))
        with np.errstate(invalid="ignore", divide="ignore"):
            rgb = np.where(total[:, None] > 0, blended / total[:, None], 0.0)
        return ColourResult(
            rgb=np.clip(np.rint(rgb), 0, 255).astype(np.uint8),
            views=(W > 0).sum(axis=1).astype(np.uint8),
            images=self.images,
            offered=self.offered,
            occluded=self.occluded,
        )


def colourize(
    xyz: F64,
    time: F64,
    images: list[ColourImage],
    camera: CameraInfo,
    T_base_optical: F64,
    trajectory: Trajectory,
    params: ColourParams | None = None,
) -> ColourResult:
    """Colour ``xyz`` from ``images`` in one call (`Colourizer` streams them)."""
    colourizer = Colourizer(xyz, time, camera, T_base_optical, trajectory, params)
    for image in images:
        colourizer.add(image)
    return colourizer.result()
