"""`lasermap_cli.colour` against the simulator's truth, a synthetic occluder and its lens model."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lasermap_cli.colour import Colourizer, ColourParams, ColourResult, LensModel, colourize
from lasermap_cli.depth2scan import pixel_rays
from lasermap_cli.errors import LogError
from lasermap_cli.geometry.trajectory import Trajectory
from lasermap_cli.io.images import CameraInfo, ColourImage
from lasermap_cli.simulate import SimulatedSurvey
from lasermap_cli.simulate.camera import (
    T_LINK_OPTICAL,
    T_base_rgb_link,
    rgb_camera_info,
    surface_rgb,
)
from tests.colour.conftest import TruthCloud

#: a coloured point carries its surface's colour when its RGB lies within this Euclidean
#: distance of the material's colour: the texture (±12 per channel, ≤ 21 together) and the
#: pixel noise (σ 3) fit inside, the nearest two materials are 80 apart
TOLERANCE = 40.0


def _camera(survey: SimulatedSurvey) -> tuple[CameraInfo, np.ndarray]:
    config = survey.config.rgb_camera
    assert config is not None
    return rgb_camera_info(config), T_base_rgb_link(config) @ T_LINK_OPTICAL


@pytest.fixture(scope="module")
def coloured(colour_survey: SimulatedSurvey, truth_cloud: TruthCloud) -> ColourResult:
    info, T_base_optical = _camera(colour_survey)
    images = [ColourImage(f.stamp, info.frame_id, f.rgb) for f in colour_survey.rgb_frames]
    return colourize(
        truth_cloud.xyz, truth_cloud.time, images, info, T_base_optical, colour_survey.gt_trajectory
    )


def _seen(survey: SimulatedSurvey, truth: TruthCloud, params: ColourParams) -> np.ndarray:
    """Points some image of their window saw: on the image, within the depths, and the ray
    from the camera to the true surface point meets nothing nearer (the scene's own cast)."""
    info, T_base_optical = _camera(survey)
    lens = LensModel(info)
    seen = np.zeros(len(truth.xyz), dtype=bool)
    for frame in survey.rgb_frames:
        sel = np.flatnonzero(np.abs(truth.time - frame.stamp) <= params.window)
        T = survey.gt_trajectory.interpolate_matrices(np.array([frame.stamp]))[0] @ T_base_optical
        q = (truth.surface[sel] - T[:3, 3]) @ T[:3, :3]
        _, _, ok = lens.project(q)
        ok &= (q[:, 2] >= params.min_depth) & (q[:, 2] <= params.max_depth)
        sel = sel[ok]
        d = truth.surface[sel] - T[:3, 3]
        dist = np.linalg.norm(d, axis=1)
        hits = survey.scene.cast(
            np.broadcast_to(T[:3, 3], d.shape),
            d / dist[:, None],
            np.full(len(sel), frame.stamp),
            max_range=50.0,
        )
        seen[sel[hits.range >= dist - 0.02]] = True
    return seen


def test_coloured_points_carry_their_surface_colour(
    coloured: ColourResult, truth_cloud: TruthCloud
) -> None:
    truth = surface_rgb(truth_cloud.material, truth_cloud.surface, 0.0)
    mask = coloured.coloured & (truth_cloud.material >= 0)
    error = np.linalg.norm(coloured.rgb[mask].astype(np.float64) - truth[mask], axis=1)
    assert mask.sum() > 1000
    assert np.mean(error <= TOLERANCE) >= 0.95


def test_points_the_camera_saw_get_a_colour(
    colour_survey: SimulatedSurvey, truth_cloud: TruthCloud, coloured: ColourResult
) -> None:
    seen = _seen(colour_survey, truth_cloud, ColourParams())
    assert seen.sum() > 1000
    assert coloured.coloured[seen].mean() >= 0.90
    assert coloured.occluded > 0  # corridor walls hide one another at the turns
    assert coloured.views.max() <= ColourParams().views


def _front_camera() -> tuple[CameraInfo, Trajectory]:
    """An 80×60 camera at the origin looking along map +x (optical z), standing still."""
    K = np.array([[60.0, 0.0, 39.5], [0.0, 60.0, 29.5], [0.0, 0.0, 1.0]])
    info = CameraInfo(0.0, "cam", 80, 60, K, (-0.05, 0.01, 0.0, 0.0, 0.0), "plumb_bob")
    R = Rotation.from_matrix(T_LINK_OPTICAL[:3, :3])  # optical axes of a body looking +x
    trajectory = Trajectory(np.array([0.0, 10.0]), Rotation.concatenate([R, R]), np.zeros((2, 3)))
    return info, trajectory


def _plane(x: float, half: float, step: float) -> np.ndarray:
    g = np.arange(-half, half + 1e-9, step)
    y, z = np.meshgrid(g, g)
    return np.column_stack([np.full(y.size, x), y.ravel(), z.ravel()])


def test_points_behind_an_occluder_take_no_colour() -> None:
    info, trajectory = _front_camera()
    wall = _plane(6.0, 2.0, 0.04)  # 6 m ahead, seen whole
    board = _plane(3.0, 0.5, 0.04)  # 3 m ahead, hides the wall's centre
    xyz = np.vstack([wall, board])
    image = np.zeros((60, 80, 3), np.uint8)
    image[:, :] = (200, 30, 30)
    result = colourize(
        xyz, np.full(len(xyz), 5.0), [ColourImage(5.0, "cam", image)], info, np.eye(4), trajectory
    )
    behind = np.zeros(len(xyz), dtype=bool)
    behind[: len(wall)] = (np.abs(wall[:, 1]) < 0.9) & (np.abs(wall[:, 2]) < 0.9)  # shadow, inset
    clear = np.zeros(len(xyz), dtype=bool)
    clear[: len(wall)] = (np.abs(wall[:, 1]) > 1.2) | (np.abs(wall[:, 2]) > 1.2)
    on_board = np.arange(len(xyz)) >= len(wall)
    assert not result.coloured[behind].any()
    assert result.coloured[on_board].all()
    assert result.coloured[clear].mean() >= 0.95
    assert (result.rgb[on_board] == (200, 30, 30)).all()


def test_images_outside_the_trajectory_or_window_colour_nothing() -> None:
    info, trajectory = _front_camera()
    xyz = _plane(4.0, 1.0, 0.1)
    image = np.full((60, 80, 3), 90, np.uint8)
    colourizer = Colourizer(xyz, np.full(len(xyz), 5.0), info, np.eye(4), trajectory)
    assert colourizer.add(ColourImage(20.0, "cam", image)) == 0  # after the trajectory
    assert colourizer.add(ColourImage(8.0, "cam", image)) == 0  # 3 s from the points
    assert colourizer.add(ColourImage(5.5, "cam", image)) == len(xyz)
    with pytest.raises(LogError, match="is 40×30, its CameraInfo 80×60"):
        colourizer.add(ColourImage(5.0, "cam", image[:30, :40]))


@pytest.mark.parametrize(
    ("model", "D"),
    [
        ("plumb_bob", (-0.2, 0.05, 0.001, -0.002, 0.0)),
        ("rational_polynomial", (-0.2, 0.05, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0)),
    ],
)
def test_projection_inverts_the_pixel_rays(model: str, D: tuple[float, ...]) -> None:
    K = np.array([[100.0, 0.0, 63.5], [0.0, 100.0, 47.5], [0.0, 0.0, 1.0]])
    info = CameraInfo(0.0, "cam", 128, 96, K, D, model)
    rays = pixel_rays(info)
    u, v, ok = LensModel(info).project(rays * 2.5)
    vv, uu = np.mgrid[0:96, 0:128]
    assert ok.all()
    assert np.max(np.hypot(u - uu.ravel(), v - vv.ravel())) < 0.01


def test_equidistant_projection_round_trip() -> None:
    K = np.array([[80.0, 0.0, 63.5], [0.0, 80.0, 47.5], [0.0, 0.0, 1.0]])
    info = CameraInfo(0.0, "fish", 128, 96, K, (0.02, -0.01, 0.0, 0.0), "equidistant")
    lens = LensModel(info)
    vv, uu = np.mgrid[0:96:5, 0:128:5].astype(np.float64)
    x, y = lens._normalised(uu.ravel(), vv.ravel())
    u, v, ok = lens.project(np.column_stack([x, y, np.ones_like(x)]))
    assert ok.all()
    assert np.max(np.hypot(u - uu.ravel(), v - vv.ravel())) < 0.01


def test_unknown_lens_model_is_refused() -> None:
    K = np.array([[80.0, 0.0, 40.0], [0.0, 80.0, 30.0], [0.0, 0.0, 1.0]])
    info = CameraInfo(0.0, "cam", 80, 60, K, (0.1,), "kannala_brandt_8")
    with pytest.raises(LogError, match="distortion model 'kannala_brandt_8' is not supported"):
        LensModel(info)


@pytest.mark.parametrize(
    ("model", "D"),
    [
        ("plumb_bob", (-0.2, 0.05, 0.001, -0.002, 0.01)),
        ("rational_polynomial", (-0.2, 0.05, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0)),
        ("equidistant", (0.02, -0.01, 0.003, 0.0)),
        ("plumb_bob", ()),
    ],
)
def test_compiled_projection_matches_the_numpy_reference(model: str, D: tuple[float, ...]) -> None:
    K = np.array([[90.0, 0.5, 64.0], [0.0, 95.0, 47.0], [0.0, 0.0, 1.0]])
    lens = LensModel(CameraInfo(0.0, "cam", 128, 96, K, D, model))
    rng = np.random.default_rng(4)
    points = rng.uniform(-6.0, 6.0, (5000, 3))
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([0.3, -0.2, 0.1]).as_matrix()
    T[:3, 3] = (0.5, -0.2, 1.0)
    u, v, z, ok = lens.transform_project(T, points, 0.3, 8.0)
    q = points @ T[:3, :3].T + T[:3, 3]
    u_ref, v_ref, ok_ref = lens.project(q)
    ok_ref &= (q[:, 2] >= 0.3) & (q[:, 2] <= 8.0)
    assert ok.sum() > 100
    np.testing.assert_array_equal(ok, ok_ref)
    np.testing.assert_allclose(u[ok], u_ref[ok], atol=1e-9)
    np.testing.assert_allclose(v[ok], v_ref[ok], atol=1e-9)
    np.testing.assert_allclose(z, q[:, 2], atol=1e-12)
