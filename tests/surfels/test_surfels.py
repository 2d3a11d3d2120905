"""Surfels against the simulator's true surfaces, the streaming merge, keys and view bits."""

from __future__ import annotations

import numpy as np
import pytest

from lasermap_cli.errors import InputError
from lasermap_cli.surfels import (
    SurfelAccumulator,
    SurfelMap,
    SurfelParams,
    VoxelSums,
    bin_directions,
    build_surfel_map,
    surfels_from_sums,
    view_bits,
)
from lasermap_cli.surfels.accumulate import unpack_keys, voxel_keys
from tests.surfels.synthetic import SyntheticSurvey


def true_voxel_normals(room: SyntheticSurvey, surfels: SurfelMap) -> tuple[np.ndarray, np.ndarray]:
    """Per surfel the true normal of its points and whether they all lie on one surface."""
    keys = voxel_keys(np.floor(room.points / surfels.voxel_size).astype(np.int64))
    order = np.argsort(keys, kind="stable")
    keys, normals = keys[order], room.normals[order]
    starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
    first = normals[starts]
    counts = np.diff(np.r_[starts, len(keys)])
    agree = np.einsum("ij,ij->i", normals, np.repeat(first, counts, axis=0))
    one_surface = np.minimum.reduceat(agree, starts) > np.cos(np.radians(0.1))
    at = np.searchsorted(keys[starts], voxel_keys(surfels.index))
    return first[at], one_surface[at]


def test_normals_agree_with_the_true_surfaces(
    room: SyntheticSurvey, room_surfels: SurfelMap
) -> None:
    truth, one_surface = true_voxel_normals(room, room_surfels)
    planar = one_surface & (room_surfels.count >= 10)
    assert planar.sum() > 3000  # walls, floor, ceiling, the table and the box
    cosine = np.einsum("ij,ij->i", room_surfels.normal[planar], truth[planar])
    # signed: the normal must also face the sensors, as the true one does
    assert np.mean(cosine >= np.cos(np.radians(2.0))) >= 0.95
    assert np.mean(cosine > 0) > 0.999
    assert np.median(room_surfels.planarity[planar]) > 0.4  # ≥ 10 random points: not a square
    # corners and edges (two surfaces in a voxel) are less planar
    mixed = ~one_surface & (room_surfels.count >= 10)
    assert np.median(room_surfels.planarity[mixed]) < np.median(room_surfels.planarity[planar])


def test_mean_and_covariance_are_those_of_the_points(
    room: SyntheticSurvey, room_surfels: SurfelMap
) -> None:
    biggest = int(np.argmax(room_surfels.count))
    ijk = np.floor(room.points / room_surfels.voxel_size).astype(np.int64)
    inside = room.points[(ijk == room_surfels.index[biggest]).all(axis=1)]
    assert len(inside) == room_surfels.count[biggest]
    np.testing.assert_allclose(room_surfels.mean[biggest], inside.mean(axis=0), atol=1e-12)
    cov = np.cov(inside.T, bias=True)
    np.testing.assert_allclose(
        room_surfels.covariance_matrices()[biggest], cov, rtol=1e-9, atol=1e-15
    )


@pytest.mark.parametrize("chunk", [997, 25_000])
def test_streaming_merge_equals_the_one_shot_build(room: SyntheticSurvey, chunk: int) -> None:
    rng = np.random.default_rng(1)
    order = rng.permutation(len(room.points))  # chunks mix voxels, as slices of a walk do
    points, origins = room.points[order], room.origins[order]
    one = VoxelSums.of_points(points, origins, 0.1)
    acc = SurfelAccumulator(0.1)
    for start in range(0, len(points), chunk):
        acc.add(points[start : start + chunk], origins[start : start + chunk])
    assert acc.points == len(points)
    np.testing.assert_array_equal(acc.sums.keys, one.keys)
    np.testing.assert_array_equal(acc.sums.counts, one.counts)
    np.testing.assert_array_equal(acc.sums.views, one.views)
    np.testing.assert_allclose(acc.sums.sums, one.sums, rtol=1e-10, atol=1e-13)
    a = surfels_from_sums(acc.sums)
    b = build_surfel_map(points, origins)
    np.testing.assert_allclose(a.mean, b.mean, atol=1e-12)
    np.testing.assert_allclose(a.covariance, b.covariance, rtol=1e-9, atol=1e-15)
    # where the normal is defined at all (λ₁ < λ₂ and λ₂ not ≪ λ₃: not a line of points):
    # rounding moves a degenerate one
    values = np.linalg.eigvalsh(b.covariance_matrices())
    defined = (values[:, 1] - values[:, 0] > 1e-3 * values[:, 2]) & (values[:, 1] > 1e-8)
    np.testing.assert_allclose(a.normal[defined], b.normal[defined], atol=1e-6)


def test_min_points_drops_sparse_voxels() -> None:
    points = np.array([[0.01, 0.01, 0.01], [0.02, 0.05, 0.01], [0.5, 0.5, 0.5]])
    origins = np.tile([0.0, 0.0, 2.0], (3, 1))
    assert len(build_surfel_map(points, origins, SurfelParams(min_points=2))) == 1
    assert len(build_surfel_map(points, origins, SurfelParams(min_points=3))) == 0
    assert SurfelParams().min_points == 4


def test_planarity_of_a_plane_a_line_and_a_blob() -> None:
    rng = np.random.default_rng(2)
    n = 400
    plane = np.column_stack([rng.uniform(0, 0.1, n), rng.uniform(0, 0.1, n), np.full(n, 0.05)])
    line = np.column_stack([rng.uniform(0, 0.1, n), np.full(n, 0.05), np.full(n, 0.05)])
    line[:, 1:] += rng.normal(0, 1e-4, (n, 2))
    blob = rng.uniform(0, 0.1, (n, 3))
    origins = np.tile([0.05, 0.05, 1.0], (n, 1))
    # one scan line across a floor: range noise along the oblique ray spans a plane with it
    ray = np.array([0.0, np.cos(np.radians(45)), -np.sin(np.radians(45))])
    scan_line = line + rng.normal(0, 0.005, n)[:, None] * ray
    figures = [
        float(build_surfel_map(p, origins).planarity[0]) for p in (plane, line, blob, scan_line)
    ]
    assert figures[0] > 0.9 and figures[1] < 0.2 and figures[2] < 0.5 and figures[3] < 0.2
    normal = build_surfel_map(plane, origins).normal[0]
    np.testing.assert_allclose(normal, [0.0, 0.0, 1.0], atol=1e-9)  # up, towards the sensor
    below = build_surfel_map(plane, origins * (1.0, 1.0, -1.0)).normal[0]
    np.testing.assert_allclose(below, [0.0, 0.0, -1.0], atol=1e-9)


def test_keys_round_trip_and_refuse_far_points() -> None:
    ijk = np.array([[0, 0, 0], [-1, 2, -3], [2**20 - 1, -(2**20), 5]])
    np.testing.assert_array_equal(unpack_keys(voxel_keys(ijk)), ijk)
    keys = voxel_keys(ijk)
    assert len(np.unique(keys)) == 3
    with pytest.raises(InputError, match="coarser voxel"):
        voxel_keys(np.array([[2**20, 0, 0]]))


def test_view_bits_of_the_bin_centres_are_their_own() -> None:
    centres = bin_directions()
    bits = view_bits(centres * 3.0)
    np.testing.assert_array_equal(bits, np.left_shift(np.uint32(1), np.arange(32, dtype=np.uint32)))
    # straight up is the top elevation band, azimuth sector 0
    assert int(view_bits(np.array([[0.0, 0.0, 1.0]]))[0]) == 1 << 24
    # a wall seen from one side only: every bit on that side
    assert int(view_bits(np.array([[1.0, 0.1, 0.0]]))[0]) == 1 << 16
    assert int(view_bits(np.array([[-1.0, 0.1, 0.0]]))[0]) == 1 << (16 + 3)


def test_accumulator_refuses_bad_input() -> None:
    with pytest.raises(InputError, match="positive"):
        SurfelAccumulator(0.0)
    with pytest.raises(InputError, match="sensor origins"):
        SurfelAccumulator(0.1).add(np.zeros((3, 3)), np.zeros((2, 3)))


def test_the_compiled_sums_match_numpy() -> None:
    """`VoxelSums.of_points` (one compiled pass) against the sums and `view_bits` in numpy."""
    rng = np.random.default_rng(3)
    points = rng.uniform(-0.5, 0.5, (5000, 3))
    origins = points + rng.normal(size=(5000, 3))
    origins[:10] = points[:10] + np.array([1.0, 0.0, 0.0])  # azimuth 0 exactly, elevation 0
    sums = VoxelSums.of_points(points, origins, 0.1)
    ijk = np.floor(points / 0.1).astype(np.int64)
    keys = voxel_keys(ijk)
    at = np.searchsorted(sums.keys, keys)
    q = points - (ijk + 0.5) * 0.1
    view = (origins - points) / np.linalg.norm(origins - points, axis=1, keepdims=True)
    expected_views = np.zeros(len(sums), np.uint32)
    np.bitwise_or.at(expected_views, at, view_bits(view))
    np.testing.assert_array_equal(sums.views, expected_views)
    np.testing.assert_array_equal(sums.counts, np.bincount(at, minlength=len(sums)))
    for column, values in ((0, q[:, 0]), (5, q[:, 0] * q[:, 2]), (11, view[:, 2])):
        expected = np.bincount(at, weights=values, minlength=len(sums))
        np.testing.assert_allclose(sums.sums[:, column], expected, rtol=1e-12, atol=1e-15)
