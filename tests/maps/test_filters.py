"""Crop, voxel down-sampling, statistical outliers and dynamic-point removal."""

from __future__ import annotations

import numpy as np

from lasermap_cli.maps.filters import (
    DynamicParams,
    crop_mask,
    dynamic_points,
    statistical_inliers,
    voxel_representatives,
)


def test_crop_and_voxel() -> None:
    rng = np.random.default_rng(0)
    xyz = rng.uniform(0, 1, (20_000, 3))
    assert crop_mask(xyz, (0, 0, 0, 0.5, 0.5, 0.5)).mean() == np.float64(
        np.all(xyz <= 0.5, axis=1).mean()
    )
    keep = voxel_representatives(xyz, 0.1)
    assert len(keep) == 1000 and np.all(np.diff(keep) > 0)
    cells = np.floor(xyz[keep] / 0.1).astype(int)
    assert len(np.unique(cells, axis=0)) == 1000  # one point per voxel


def test_statistical_outliers_removed() -> None:
    rng = np.random.default_rng(1)
    xyz = np.vstack([rng.normal(0, 0.05, (5000, 3)), rng.uniform(2, 3, (20, 3))])
    keep = statistical_inliers(xyz, neighbors=20, std_ratio=2.0)
    assert np.all(keep[keep >= 5000].size == 0)
    assert len(keep) > 4700


def test_person_walking_by_is_removed_static_scene_kept() -> None:
    """A wall scanned for 20 s from a sensor moving along x; a 'person' stands between sensor and
    wall for one second. Rays of the other seconds pass through the person's voxels."""
    rng = np.random.default_rng(3)
    times = np.sort(rng.uniform(0, 20, 60_000))
    sensor = np.column_stack([times * 0.2, np.zeros_like(times), np.full_like(times, 1.0)])
    wall = np.column_stack(
        [rng.uniform(-1, 5, len(times)), np.full(len(times), 4.0), rng.uniform(0, 2, len(times))]
    )
    person = (times > 9.5) & (times < 10.5)
    points = wall.copy()
    points[person] = np.column_stack(
        [
            rng.uniform(1.8, 2.2, person.sum()),
            rng.uniform(1.9, 2.1, person.sum()),
            rng.uniform(0.6, 1.4, person.sum()),
        ]
    )
    result = dynamic_points(points, times, sensor, DynamicParams(voxel=0.2, min_time_gap=2.0))
    assert result.dynamic[person].mean() > 0.9
    assert result.dynamic[~person].mean() < 0.01
    assert result.rays_cast == len(times) and result.voxels_dynamic > 0


def test_the_pass_counts_do_not_depend_on_how_the_rays_are_split_over_threads() -> None:
    """The rays are walked in chunks on a thread per core, each thread counting into its own
    array: any chunking gives the single-chunk counts exactly."""
    from lasermap_cli.maps import filters

    rng = np.random.default_rng(7)
    times = np.sort(rng.uniform(0, 30, 20_000))
    sensor = np.column_stack([np.cos(times / 5), np.sin(times / 5), np.full_like(times, 1.2)])
    points = rng.uniform(-4, 4, (len(times), 3))
    whole = filters.dynamic_points(points, times, sensor)
    original = filters._passes

    def small_chunks(*args, **kwargs):  # type: ignore[no-untyped-def]
        return original(*args, chunk=997)

    filters._passes = small_chunks  # type: ignore[assignment]
    try:
        split = filters.dynamic_points(points, times, sensor)
    finally:
        filters._passes = original  # type: ignore[assignment]
    assert whole.cells_traversed > 100_000 and whole.voxels_dynamic > 0
    np.testing.assert_array_equal(whole.dynamic, split.dynamic)
    assert (whole.cells_traversed, whole.rays_cast) == (split.cells_traversed, split.rays_cast)
