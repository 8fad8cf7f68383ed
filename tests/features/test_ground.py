"""Ground by normal direction."""

from __future__ import annotations

import numpy as np

from workbench.features import ground_normal, segment_ground


def test_the_ground_normal_is_the_median_normal_pointing_up() -> None:
    slope = np.radians(10)
    g = np.array([-np.sin(slope), 0.0, np.cos(slope)])
    normals = np.vstack([np.tile(g, (80, 1)), np.tile(-g, (5, 1)), np.tile([1.0, 0, 0], (15, 1))])
    np.testing.assert_allclose(ground_normal(normals), g, atol=1e-12)


def test_points_are_ground_when_their_normal_is_within_the_cosine_threshold() -> None:
    cos_t = 0.85
    tilt = np.radians([0, 20, 31, 33, 60, 90])  # arccos(0.85) is 31.8 degrees
    normals = np.stack([np.sin(tilt), np.zeros_like(tilt), np.cos(tilt)], axis=1)
    seg = segment_ground(normals, cos_t, normal=[0.0, 0.0, 1.0])
    assert seg.is_ground.tolist() == [True, True, True, False, False, False]


def test_normals_pointing_down_count_like_up_and_nan_normals_are_never_ground() -> None:
    normals = np.array([[0.0, 0.0, -1.0], [np.nan, np.nan, np.nan], [0.0, 0.0, 1.0]])
    seg = segment_ground(normals)
    assert seg.is_ground.tolist() == [True, False, True]
    assert seg.ground_normal[2] > 0


def test_without_any_normal_the_ground_normal_is_up() -> None:
    np.testing.assert_array_equal(ground_normal(np.full((3, 3), np.nan)), [0.0, 0.0, 1.0])
