"""Virtual 2D laser scans from depth images at an arbitrary virtual laser pose (paper 003, §3.1).

Each pixel ``u = (u, v)`` with depth ``d`` is back-projected into the camera frame,
``p^c = d · K⁻¹ [u v 1]ᵀ`` (eq. 1; with lens distortion the normalised coordinates are
undistorted first, so ``p^c = d · ray(u, v)`` with ``ray_z = 1``), moved into the virtual laser
frame, ``p^v = T_v_c · p^c`` (eqs. 2–3), and kept when ``|p^v_z| ≤ ε`` (eq. 4). Each angular
bin of the scan then takes the nearest kept point's planar range ``hypot(p^v_x, p^v_y)``;
bins without one are ``+inf`` (REP 117: nothing within range). A pixel without a valid depth
(0, NaN, outside ``[depth_min, depth_max]``) never becomes a return.

The nearest point of a bin lies anywhere in it, but the scan puts it on the bin's centre ray:
on a surface seen at a grazing angle (a corridor's walls ahead) the nearest point sits at the
bin's near edge, so the wall is drawn closer than it is, by the same amount in every scan, and
2D SLAM reads the corridor as moving with the sensor. ``footprint`` < 1 takes the nearest
point within that fraction of the bin around its centre ray (the whole bin when that part
holds none), as a laser beam of that width would: with a 512 px camera and 0.5° bins,
``footprint`` 0.25 cut the slam2d ATE of simulated corridor walks (3 seeds, wheel odometry)
from 12–16 cm to 4–8 cm (tests/benchmarks/bench_depth2scan.py). 1 is the paper's rule.

Speed: ``p^v = d · (R ray) + t`` is linear in ``d``, so ``R ray`` is computed once per camera
and pose, and so is the set of pixels whose ray can meet the band at any depth within range;
a frame touches only those pixels (a gather, a multiply-add and a compare each), and only the
few inside the band get an angle and a range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.errors import LogError
from lasermap_cli.io.images import CameraInfo, DepthImage
from lasermap_cli.io.records import LaserScan

__all__ = [
    "VirtualScanParams",
    "VirtualScanner",
    "pixel_rays",
    "undistort_normalized",
]

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]

#: fixed-point iterations of the undistortion; 20 bring plumb-bob residuals below 1e-9 px·f
#: for Kinect-like lenses (|k1| < 0.3) within the image
_UNDISTORT_ITERATIONS = 20
_MODELS = ("plumb_bob", "rational_polynomial")


@dataclass(frozen=True)
class VirtualScanParams:
    """A virtual scan: its band ``band`` (ε, m) around the virtual xy plane, ``beams`` bins
    from ``angle_min`` to ``angle_max`` (rad, both bins' centres), and the camera's valid
    depth ``depth_min``…``depth_max`` (m, along the optical axis; Kinect v2: 0.5–4.5 m);
    ``footprint`` the fraction of a bin around its centre ray whose nearest point is preferred
    (1: the whole bin, paper 003; see the module docstring)."""

    band: float = 0.05
    angle_min: float = -math.pi / 3
    angle_max: float = math.pi / 3
    beams: int = 240
    depth_min: float = 0.5
    depth_max: float = 4.5
    footprint: float = 1.0

    def __post_init__(self) -> None:
        if not (self.band > 0 and self.beams >= 2 and self.angle_max > self.angle_min):
            raise ValueError(f"not a virtual scan: {self}")
        if not 0 < self.footprint <= 1:
            raise ValueError(f"footprint {self.footprint} is not a fraction of a bin in (0, 1]")
        if not (0 <= self.depth_min < self.depth_max):
            raise ValueError(f"depth range {self.depth_min}…{self.depth_max} m is empty")

    @property
    def angle_increment(self) -> float:
        return (self.angle_max - self.angle_min) / (self.beams - 1)


def undistort_normalized(x_d: F64, y_d: F64, D: tuple[float, ...], model: str) -> tuple[F64, F64]:
    """Invert the plumb-bob / rational-polynomial lens model on normalised image coordinates
    by fixed-point iteration (as OpenCV's ``undistortPoints``): ``x = (x_d − Δx(x)) / g(x)``."""
    k = [*D, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:8]
    k1, k2, p1, p2, k3, k4, k5, k6 = k
    x, y = x_d.copy(), y_d.copy()
    for _ in range(_UNDISTORT_ITERATIONS):
        r2 = x * x + y * y
        g = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
        dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        x = (x_d - dx) / g
        y = (y_d - dy) / g
    return x, y


def pixel_rays(info: CameraInfo) -> F64:
    """(H·W, 3) ray per pixel (row-major), scaled so that ``z = 1``: a pixel of depth ``d``
    lies at ``d · ray`` in the camera frame. Distortion other than plumb_bob /
    rational_polynomial is a `LogError` (its rays would be wrong)."""
    if info.distorted and info.distortion_model not in _MODELS:
        raise LogError(
            f"CameraInfo of {info.frame_id!r}: distortion model {info.distortion_model!r} is not "
            f"supported ({', '.join(_MODELS)}); rectify the depth images first"
        )
    K = info.K
    fx, fy, cx, cy, skew = K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]
    v, u = np.mgrid[0 : info.height, 0 : info.width].astype(np.float64)
    y = (v.ravel() - cy) / fy
    x = (u.ravel() - cx - skew * y) / fx
    if info.distorted:
        x, y = undistort_normalized(x, y, info.D, info.distortion_model)
    return np.column_stack([x, y, np.ones_like(x)])


class VirtualScanner:
    """Turns depth images of one camera into virtual scans in one virtual laser frame.

    ``T_virtual_camera`` maps camera-frame points into the virtual laser frame (paper 003's
    ``T_c^v = (T_v^r)⁻¹ T_c^r``). Built once per CameraInfo and pose (see module docstring).
    """

    def __init__(
        self, info: CameraInfo, T_virtual_camera: F64, params: VirtualScanParams | None = None
    ) -> None:
        self.info = info
        self.params = p = params or VirtualScanParams()
        T = np.asarray(T_virtual_camera, dtype=np.float64)
        rays = pixel_rays(info) @ T[:3, :3].T  # R·ray per pixel, camera → virtual
        t = T[:3, 3]
        # z(d) = d·a_z + t_z is linear: the pixel can meet the band iff [z(dmin), z(dmax)]
        # overlaps [−ε, ε]
        z_lo = p.depth_min * rays[:, 2] + t[2]
        z_hi = p.depth_max * rays[:, 2] + t[2]
        reach = (np.minimum(z_lo, z_hi) <= p.band) & (np.maximum(z_lo, z_hi) >= -p.band)
        self.pixels = np.flatnonzero(reach).astype(np.intp)
        self._a = [np.ascontiguousarray(rays[self.pixels, i], dtype=np.float32) for i in range(3)]
        self._t = [np.float32(v) for v in t]
        norm = np.linalg.norm(rays[self.pixels, :2], axis=1).max(initial=0.0)
        #: every return is shorter than this (the LaserScan's range_max)
        self.range_max = float(p.depth_max * norm + np.linalg.norm(t[:2]) + 1e-3)

    def ranges(self, depth: F32) -> F32:
        """(beams,) float32 nearest planar range per bin (m), ``+inf`` where the bin has none."""
        p = self.params
        h, w = depth.shape
        if (h, w) != (self.info.height, self.info.width):
            raise LogError(
                f"depth image of {w}×{h} px does not match its CameraInfo "
                f"({self.info.width}×{self.info.height} px)"
            )
        d = depth.reshape(-1).take(self.pixels)
        ax, ay, az = self._a
        tx, ty, tz = self._t
        z = d * az
        z += tz
        keep = np.abs(z) <= np.float32(p.band)
        keep &= d >= np.float32(p.depth_min)  # NaN compares False: never a return
        keep &= d <= np.float32(p.depth_max)
        idx = np.flatnonzero(keep)
        out = np.full(p.beams, np.inf, dtype=np.float32)
        if idx.size == 0:
            return out
        dk = d[idx]
        x = dk * ax[idx] + tx
        y = dk * ay[idx] + ty
        f = (np.arctan2(y, x) - np.float32(p.angle_min)) / np.float32(p.angle_increment)
        b = np.rint(f)
        inside = (b >= 0) & (b < p.beams)
        bins = b[inside].astype(np.intp)
        r = np.hypot(x[inside], y[inside])
        np.minimum.at(out, bins, r)
        if p.footprint < 1.0:
            central = np.abs(f[inside] - b[inside]) <= np.float32(p.footprint / 2)
            centre = np.full(p.beams, np.inf, dtype=np.float32)
            np.minimum.at(centre, bins[central], r[central])
            out = np.where(np.isfinite(centre), centre, out)
        return out

    def scan(self, image: DepthImage, frame_id: str) -> LaserScan:
        """The virtual `LaserScan` of ``image`` in ``frame_id``: the image's stamp, every beam
        at that instant (``time_increment`` 0)."""
        p = self.params
        return LaserScan(
            stamp=image.stamp,
            frame_id=frame_id,
            angle_min=p.angle_min,
            angle_increment=p.angle_increment,
            time_increment=0.0,
            scan_time=0.0,
            range_min=0.0,
            range_max=self.range_max,
            ranges=self.ranges(image.depth),
        )
