"""`column_min` / `column_max` agree with numpy's ``min(axis=0)`` / ``max(axis=0)``."""

from __future__ import annotations

import numpy as np
import pytest

from lasermap_cli.geometry.bounds import column_max, column_min


@pytest.mark.parametrize("dtype", [np.float64, np.float32, np.int64])
def test_the_bounds_are_numpys(dtype: type) -> None:
    a = (np.random.default_rng(0).normal(0, 100, (1000, 3))).astype(dtype)
    np.testing.assert_array_equal(column_min(a), a.min(axis=0))
    np.testing.assert_array_equal(column_max(a), a.max(axis=0))
    assert column_min(a).dtype == a.dtype
    np.testing.assert_array_equal(column_min(a[:, :2]), a[:, :2].min(axis=0))


def test_nan_propagates_and_empty_raises_as_in_numpy() -> None:
    a = np.ones((4, 3))
    a[2, 1] = np.nan
    assert np.isnan(column_min(a)[1]) and np.isnan(column_max(a)[1])
    with pytest.raises(ValueError):
        column_min(np.zeros((0, 3)))


def test_dense_unique_is_numpys_unique() -> None:
    from lasermap_cli.geometry.hashgrid import dense_unique

    keys = np.random.default_rng(1).integers(0, 5000, 30_000) * 3
    uniq, inverse, counts, table = dense_unique(keys, 15_000)
    want = np.unique(keys, return_inverse=True, return_counts=True)
    for got, expected in zip((uniq, inverse, counts), want, strict=True):
        np.testing.assert_array_equal(got, expected)
    assert table[1] == -1 and np.array_equal(table[uniq], np.arange(len(uniq)))
