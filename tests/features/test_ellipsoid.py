"""Algebraic ellipsoid fits: the study's raw residual and the invariant score."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from workbench.features import fit_ellipsoid


def _ellipsoid_cap(n: int, axes: tuple[float, float, float], seed: int = 0) -> np.ndarray:
    """The part of an ellipsoid seen from -x and above (the far side hidden)."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(3 * n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d = d[(d[:, 0] < 0.3) & (d[:, 2] > -0.2)][:n]
    return d * axes + [2.0, 0.3, -0.1]


def _box_faces(n: int, size: tuple[float, float, float], seed: int = 0) -> np.ndarray:
    """Front, left and top faces of a box, as seen from the front left above."""
    rng = np.random.default_rng(seed)
    a, b, c = size
    u = rng.uniform(size=(n, 2))
    face = rng.integers(0, 3, n)
    pts = np.where(face[:, None] == 0, np.c_[np.zeros(n), u[:, 0] * b, u[:, 1] * c],
                   np.where(face[:, None] == 1, np.c_[u[:, 0] * a, np.zeros(n), u[:, 1] * c],
                            np.c_[u[:, 0] * a, u[:, 1] * b, np.full(n, c)]))
    return pts + np.array([2.0, 0.3, -0.3])


def test_points_on_an_ellipsoid_score_zero() -> None:
    fit = fit_ellipsoid(_ellipsoid_cap(500, (0.3, 0.2, 0.15)))
    assert fit.score == pytest.approx(0.0, abs=1e-6)
    assert fit.rms == pytest.approx(0.0, abs=1e-9)
    assert fit.n_points == 500


def test_the_raw_fit_has_unit_coefficients_and_reports_their_rms_residual() -> None:
    pts = _box_faces(300, (0.3, 0.3, 0.2))
    fit = fit_ellipsoid(pts)
    w = np.asarray(fit.coefficients)
    x, y, z = pts.T
    design = np.stack([x * x, y * y, z * z, 2 * x * y, 2 * x * z, 2 * y * z, 2 * x, 2 * y, 2 * z,
                       np.ones(len(x))], axis=1)
    assert np.linalg.norm(w) == pytest.approx(1.0)
    assert fit.rms == pytest.approx(math.sqrt(np.mean((design @ w) ** 2)))
    # it is the least residual over unit coefficient vectors: no random direction does better
    rng = np.random.default_rng(0)
    for _ in range(20):
        v = w + rng.normal(0, 0.05, 10)
        v /= np.linalg.norm(v)
        assert math.sqrt(np.mean((design @ v) ** 2)) >= fit.rms - 1e-12


def test_boxes_score_far_above_ellipsoids_of_the_same_size_with_noise() -> None:
    rng = np.random.default_rng(3)
    ell = _ellipsoid_cap(800, (0.2, 0.2, 0.15)) + rng.normal(0, 0.004, (800, 3))
    box = _box_faces(800, (0.4, 0.4, 0.3)) + rng.normal(0, 0.004, (800, 3))
    assert fit_ellipsoid(box).score > 5 * fit_ellipsoid(ell).score


@pytest.mark.parametrize("seed", range(5))
def test_the_best_ellipsoid_never_fits_better_than_the_best_quadric(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(200, 3)) * rng.uniform(0.1, 1.0, 3)
    fit = fit_ellipsoid(pts)
    assert fit.score >= fit.quadric_score - 1e-12


def test_too_few_points_give_nan() -> None:
    fit = fit_ellipsoid(np.random.default_rng(0).normal(size=(9, 3)))
    assert math.isnan(fit.score)
    assert math.isnan(fit.rms)


@settings(max_examples=25, deadline=None)
@given(angles=st.tuples(*[st.floats(-math.pi, math.pi)] * 3),
       shift=st.tuples(*[st.floats(-10, 10)] * 3), scale=st.floats(0.1, 10))
def test_the_score_is_invariant_to_rigid_motion_and_scale(
        angles: tuple[float, float, float], shift: tuple[float, float, float], scale: float) -> None:
    pts = _box_faces(300, (0.3, 0.25, 0.2), seed=1) + np.random.default_rng(2).normal(0, 0.003, (300, 3))
    moved = scale * Rotation.from_euler("xyz", angles).apply(pts) + shift
    a, b = fit_ellipsoid(pts), fit_ellipsoid(moved)
    assert b.score == pytest.approx(a.score, rel=1e-6)
    assert b.quadric_score == pytest.approx(a.quadric_score, rel=1e-6)


def test_the_study_raw_residual_depends_on_where_the_rock_is_and_on_its_size() -> None:
    pts = _box_faces(300, (0.3, 0.25, 0.2), seed=1) - np.array([2.0, 0.3, -0.3])  # corner at the origin
    near_spot, far_spot = np.array([1.0, 0.0, -0.3]), np.array([3.0, 0.0, -0.3])
    near, far = fit_ellipsoid(pts + near_spot), fit_ellipsoid(pts + far_spot)
    big = fit_ellipsoid(2 * pts + near_spot)
    assert far.rms < 0.7 * near.rms
    assert big.rms > 1.5 * near.rms
    assert far.score == pytest.approx(near.score) == pytest.approx(big.score)
