"""Voxel downsampling, as ingest uses it for the viewing copy of each cloud."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.core import FeatureError
from workbench.features import voxel_downsample


def test_points_in_one_voxel_merge_into_their_mean() -> None:
    pts = np.array([[0.01, 0.01, 0.01], [0.03, 0.03, 0.03], [1.01, 0.0, 0.0]])
    grid = voxel_downsample(pts, 0.05)
    np.testing.assert_allclose(grid.centroids, [[0.02, 0.02, 0.02], [1.01, 0.0, 0.0]])
    assert grid.counts.tolist() == [2, 1]


@pytest.mark.parametrize("n", [10, 5000])
def test_result_does_not_depend_on_point_order_sparse_or_dense(n: int) -> None:
    rng = np.random.default_rng(n)
    pts = rng.normal(0, 3 if n == 10 else 0.3, (n, 3))
    a = voxel_downsample(pts, 0.05)
    b = voxel_downsample(pts[rng.permutation(n)], 0.05)
    np.testing.assert_allclose(a.centroids, b.centroids)
    assert a.counts.sum() == n


def test_non_finite_points_and_bad_sizes_are_refused() -> None:
    with pytest.raises(FeatureError):
        voxel_downsample(np.array([[np.nan, 0, 0]]), 0.05)
    with pytest.raises(FeatureError):
        voxel_downsample(np.zeros((3, 3)), 0.0)
