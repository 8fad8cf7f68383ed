"""Rigid transforms and crops."""

from __future__ import annotations

import math

import numpy as np
import pytest

from workbench.core import FeatureError
from workbench.features import crop_points, rigid_transform


def _rot_z(deg: float, t: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    a = math.radians(deg)
    m = np.eye(4)
    m[:3, :3] = [[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]]
    m[:3, 3] = t
    return m


def test_a_transform_rotates_then_translates() -> None:
    out = rigid_transform(np.array([[1.0, 0.0, 0.0]]), _rot_z(90, (0.0, 0.0, 2.0)))
    np.testing.assert_allclose(out, [[0.0, 1.0, 2.0]], atol=1e-12)


def test_a_transform_and_its_inverse_give_the_points_back_and_keep_float32() -> None:
    pts = np.random.default_rng(0).normal(size=(100, 3)).astype(np.float32)
    m = _rot_z(33, (1.0, -2.0, 0.5))
    there = rigid_transform(pts, m)
    assert there.dtype == np.float32
    np.testing.assert_allclose(rigid_transform(there, np.linalg.inv(m)), pts, atol=1e-5)


@pytest.mark.parametrize("bad", [np.eye(3), np.diag([1.0, 1.0, -1.0, 1.0]), np.diag([2.0, 1.0, 1.0, 1.0]),
                                 np.vstack([np.eye(4)[:3], [0.0, 0.0, 1.0, 1.0]])])
def test_matrices_that_are_not_rigid_transforms_are_refused(bad: np.ndarray) -> None:
    with pytest.raises(FeatureError, match="transform matrix"):
        rigid_transform(np.zeros((1, 3)), bad)


def test_crop_keeps_the_closed_box_and_drops_non_finite_points() -> None:
    pts = np.array([[0.0, 0.0, 0.0], [4.0, 2.5, 2.0], [4.01, 0, 0], [np.nan, 0, 0], [1, -2.6, 0]])
    mask = crop_points(pts, (0.0, 4.0), (-2.5, 2.5), (-2.0, 2.0))
    assert mask.tolist() == [True, True, False, False, False]


def test_points_must_be_an_n_by_3_array() -> None:
    with pytest.raises(FeatureError, match=r"\(N, 3\)"):
        crop_points(np.zeros((4, 2)), (0, 1), (0, 1), (0, 1))
