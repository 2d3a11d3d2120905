"""Virtual scans (depth2scan.py) against analytic geometry and against the simulated scene."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from numpy.typing import NDArray

from lasermap_cli.depth2scan import (
    VirtualScanner,
    VirtualScanParams,
    pixel_rays,
    undistort_normalized,
)
from lasermap_cli.geometry.se3 import from_rotation_translation, invert, rpy_deg_to_rotation
from lasermap_cli.io.images import CameraInfo, DepthImage
from lasermap_cli.simulate import SimulatedSurvey
from lasermap_cli.simulate.camera import T_LINK_OPTICAL, T_base_link, camera_info

W, H = 160, 120
F = 100.0
INFO = CameraInfo(0.0, "optical", W, H, np.array([[F, 0, 79.5], [0, F, 59.5], [0, 0, 1.0]]), (), "")


def _pose(xyz: tuple[float, float, float], rpy_deg: tuple[float, float, float]) -> np.ndarray:
    return from_rotation_translation(rpy_deg_to_rotation(rpy_deg), xyz)


def test_undistortion_inverts_the_plumb_bob_model() -> None:
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-0.7, 0.7, 1000), rng.uniform(-0.55, 0.55, 1000)
    k1, k2, p1, p2, k3 = 0.09, -0.27, 0.001, -0.002, 0.1
    r2 = x * x + y * y
    g = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    x_d = x * g + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    y_d = y * g + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    xu, yu = undistort_normalized(x_d, y_d, (k1, k2, p1, p2, k3), "plumb_bob")
    assert np.abs(xu - x).max() < 1e-9 and np.abs(yu - y).max() < 1e-9


def test_wall_in_front_gives_its_exact_ranges() -> None:
    """A camera looking along +x of the virtual frame (the optical frame turned, 0.1 m above the
    plane) at a wall x = 2 m: every beam that sees it has range 2 / cos(angle)."""
    T_virtual_optical = _pose((0.0, 0.0, 0.1), (0.0, 0.0, 0.0)) @ T_LINK_OPTICAL
    rays = pixel_rays(INFO) @ T_virtual_optical[:3, :3].T  # in the virtual frame, per unit depth
    depth = (2.0 / rays[:, 0]).astype(np.float32).reshape(H, W)  # along the optical axis
    params = VirtualScanParams(band=0.05, angle_min=-0.6, angle_max=0.6, beams=61)
    ranges = VirtualScanner(INFO, T_virtual_optical, params).ranges(depth)
    angles = params.angle_min + params.angle_increment * np.arange(params.beams)
    seen = np.abs(angles) < math.atan(79.5 / F) - 0.01
    assert np.isfinite(ranges[seen]).all()
    # the nearest point in a bin of 1.15°: within the bin's half width of the centre's range
    np.testing.assert_allclose(ranges[seen], 2.0 / np.cos(angles[seen]), rtol=0, atol=0.02)
    assert np.isinf(ranges[~seen]).all()


def test_invalid_depth_never_returns() -> None:
    T = _pose((0.0, 0.0, 0.1), (0.0, 0.0, 0.0)) @ T_LINK_OPTICAL
    scanner = VirtualScanner(INFO, T, VirtualScanParams(depth_min=0.5, depth_max=4.5))
    for value in (0.0, np.nan, 4.6, 0.3, -2.0, np.inf):
        ranges = scanner.ranges(np.full((H, W), value, np.float32))
        assert np.isinf(ranges).all() and (ranges > 0).all(), value


def _beam_ends_world(
    survey: SimulatedSurvey,
    T_base_virtual: NDArray[np.float64],
    params: VirtualScanParams,
    frames: int = 20,
) -> NDArray[np.float64]:
    """World points of every return of the virtual scans of ``frames`` frames of the survey."""
    camera = survey.config.depth_camera
    assert camera is not None
    T_base_optical = T_base_link(camera) @ T_LINK_OPTICAL
    scanner = VirtualScanner(camera_info(camera), invert(T_base_virtual) @ T_base_optical, params)
    angles = params.angle_min + params.angle_increment * np.arange(params.beams)
    step = max(1, len(survey.depth_frames) // frames)
    ends = []
    for frame in survey.depth_frames[::step]:
        r = scanner.scan(DepthImage(frame.stamp, "optical", frame.depth), "virtual").ranges
        ok = np.isfinite(r)
        local = np.column_stack([r[ok] * np.cos(angles[ok]), r[ok] * np.sin(angles[ok])])
        local = np.column_stack([local, np.zeros(len(local)), np.ones(len(local))])
        T_world_base = survey.gt_trajectory.interpolate_matrices([frame.stamp])[0]
        ends.append((local @ (T_world_base @ T_base_virtual).T)[:, :3])
    return np.concatenate(ends)


# virtual laser poses in base_link: the profiler's plane (below the camera), and one 0.3 m
# lower than the camera, rolled, pitched and yawed
POSES = {
    "profiler_plane": ((0.12, 0.0, 0.08), (0.0, 0.0, 0.0)),
    "lower_tilted": ((0.15, 0.02, -0.1), (3.0, -4.0, 10.0)),
}


@pytest.mark.parametrize("pose", POSES.values(), ids=POSES.keys())
def test_virtual_scan_lies_on_the_scene(
    depth_survey: SimulatedSurvey,
    scene_distance: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    pose: tuple[tuple[float, float, float], tuple[float, float, float]],
) -> None:
    """Paper 003's claim at any virtual pose: ≥ 95 % of the returns within 2 cm of the true
    surfaces, from noisy depth with holes (simulated Kinect v2 at quarter resolution)."""
    params = VirtualScanParams(band=0.05, beams=240)  # 0.5° bins: 1° ones cost 1.7 cm at 4 m
    T_base_virtual = _pose(*pose)
    ends = _beam_ends_world(depth_survey, T_base_virtual, params)
    assert len(ends) > 500
    near = scene_distance(ends) <= 0.02
    assert near.mean() >= 0.95, f"{near.mean():.3f} of {len(ends)} returns within 2 cm"
    # the test can fail: the same scans placed 5 cm off are not on the surfaces
    shifted = _pose((pose[0][0] + 0.05, pose[0][1] + 0.05, pose[0][2]), pose[1])
    wrong = _beam_ends_world(depth_survey, T_base_virtual, params)
    wrong = (wrong - T_base_virtual[:3, 3]) + shifted[:3, 3]  # shift in the world is enough here
    assert (scene_distance(wrong) <= 0.02).mean() < 0.6


def test_a_narrow_footprint_draws_a_grazing_wall_truer() -> None:
    """A wall along the view (y = 0.8 m) seen at 6–30°: the nearest point of a 1° bin sits at its
    near edge and the wall is drawn closer; a footprint of a quarter bin is 4× truer."""
    info = CameraInfo(
        0.0,
        "optical",
        640,
        60,
        np.array([[600.0, 0, 319.5], [0, 600.0, 29.5], [0, 0, 1.0]]),
        (),
        "",
    )
    T_virtual_optical = _pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)) @ T_LINK_OPTICAL
    rays = pixel_rays(info) @ T_virtual_optical[:3, :3].T
    with np.errstate(divide="ignore"):
        depth = np.where(rays[:, 1] > 0.1, 0.8 / rays[:, 1], np.nan)  # only the left wall
    depth = depth.astype(np.float32).reshape(60, 640)
    errors = {}
    for footprint in (1.0, 0.25):
        params = VirtualScanParams(
            angle_min=-0.5, angle_max=0.5, beams=58, depth_max=10.0, footprint=footprint
        )
        ranges = VirtualScanner(info, T_virtual_optical, params).ranges(depth)
        angles = params.angle_min + params.angle_increment * np.arange(params.beams)
        ok = np.isfinite(ranges)
        assert ok.sum() > 15
        errors[footprint] = np.abs(ranges[ok] * np.sin(angles[ok]) - 0.8).mean()
    assert errors[1.0] > 0.01  # about 2 cm: the paper's rule is biased here
    assert errors[0.25] < errors[1.0] / 3
