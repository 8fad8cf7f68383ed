"""The surface around an obstacle, theta and slope."""

from __future__ import annotations

import math

import numpy as np
import pytest

from workbench.features import (
    Box,
    mean_normal,
    plane_normal,
    robust_plane_normal,
    surface_normal_angles,
    surface_points,
)


def _normal(slope_deg: float, azimuth_deg: float = 0.0) -> np.ndarray:
    """Normal of ground rising by ``slope_deg`` towards ``azimuth_deg`` (0: away from the robot)."""
    s, a = math.radians(slope_deg), math.radians(azimuth_deg)
    return np.array([-math.sin(s) * math.cos(a), -math.sin(s) * math.sin(a), math.cos(s)])


def test_flat_ground_gives_theta_of_a_right_angle_wherever_the_rock_is() -> None:
    for obstacle in ([2.0, 0.0, -0.3], [1.0, -1.0, -0.2], [0.5, 2.0, 0.4]):
        angles = surface_normal_angles([0.0, 0.0, 1.0], obstacle)
        assert angles.theta_rad == pytest.approx(math.pi / 2)
        assert angles.slope_rad == pytest.approx(0.0)


@pytest.mark.parametrize("slope_deg", [5.0, 10.0, 20.0])
def test_uphill_raises_theta_by_the_slope_and_downhill_lowers_it(slope_deg: float) -> None:
    up = surface_normal_angles(_normal(slope_deg), [2.0, 0.0, 0.0])
    down = surface_normal_angles(_normal(-slope_deg), [2.0, 0.0, 0.0])
    assert up.theta_rad == pytest.approx(math.pi / 2 + math.radians(slope_deg))
    assert down.theta_rad == pytest.approx(math.pi / 2 - math.radians(slope_deg))
    assert up.slope_rad == pytest.approx(math.radians(slope_deg)) == pytest.approx(down.slope_rad)


def test_a_slope_across_the_approach_changes_the_slope_but_not_theta() -> None:
    angles = surface_normal_angles(_normal(12.0, azimuth_deg=90.0), [2.0, 0.0, 0.0])
    assert angles.theta_rad == pytest.approx(math.pi / 2)
    assert angles.slope_rad == pytest.approx(math.radians(12.0))


def test_the_theta_references() -> None:
    n = _normal(10.0)
    obstacle = [1.0, 0.0, -0.3]  # below the robot origin, as rocks are
    horizontal = surface_normal_angles(n, obstacle, reference="horizontal").theta_rad
    displacement = surface_normal_angles(n, obstacle, reference="displacement").theta_rad
    forward = surface_normal_angles(n, [1.0, 1.0, -0.3], reference="forward").theta_rad
    assert horizontal == pytest.approx(math.radians(100))
    assert displacement > horizontal + math.radians(10)  # the robot frame's height leaks in
    assert forward == pytest.approx(math.radians(100))


def test_surface_points_lie_in_the_scaled_footprint_and_not_below_its_floor() -> None:
    box = Box((1.0, -0.2, -0.3), (1.4, 0.2, -0.1))  # scaled by 1.5: x 0.9..1.5, y -0.3..0.3, z >= -0.35
    pts = np.array([[1.45, 0.25, -0.3], [1.55, 0.0, -0.3], [1.2, 0.0, -0.36], [0.95, -0.29, -0.34]])
    assert surface_points(pts, box, 1.5).tolist() == [True, False, False, True]


def test_the_plane_normal_of_sloped_ground_and_the_mean_of_its_normals_agree() -> None:
    rng = np.random.default_rng(0)
    n = _normal(15.0)
    ab = rng.uniform(-0.3, 0.3, size=(200, 2))
    pts = np.c_[ab, -(n[0] * ab[:, 0] + n[1] * ab[:, 1]) / n[2]]
    np.testing.assert_allclose(plane_normal(pts), n, atol=1e-9)
    np.testing.assert_allclose(mean_normal(np.vstack([np.tile(n, (5, 1)), -n])), n, atol=1e-12)


def test_without_a_surface_the_angles_are_nan() -> None:
    assert math.isnan(surface_normal_angles(plane_normal(np.zeros((2, 3))), [1.0, 0, 0]).theta_rad)


def _plane_points(n: np.ndarray, count: int, half_m: float, rng: np.random.Generator) -> np.ndarray:
    ab = rng.uniform(-half_m, half_m, size=(count, 2))
    return np.c_[ab, -(n[0] * ab[:, 0] + n[1] * ab[:, 1]) / n[2] + rng.normal(0, 0.004, count)]


def test_the_robust_plane_ignores_a_rock_top_labelled_ground_that_tilts_the_plain_plane() -> None:
    rng = np.random.default_rng(1)
    n = _normal(8.0)
    ground = _plane_points(n, 60, 0.2, rng)
    top = np.c_[rng.uniform(0.1, 0.2, (15, 2)), np.full(15, 0.12)]  # flat top of a pebble at one edge
    pts = np.vstack([ground, top])
    def tilt(m: np.ndarray) -> float:
        return math.degrees(math.acos(min(1.0, float(m @ n))))
    assert tilt(plane_normal(pts)) > 10.0
    assert tilt(robust_plane_normal(pts)) < 1.0


def test_the_robust_plane_refuses_too_few_points_and_a_thin_strip() -> None:
    rng = np.random.default_rng(2)
    n = _normal(5.0)
    pts = _plane_points(n, 80, 0.3, rng)
    assert np.isfinite(robust_plane_normal(pts, min_points=50, min_spread_m=0.02)).all()
    assert np.isnan(robust_plane_normal(pts[:20], min_points=50)).all()
    strip = pts.copy()
    strip[:, 1] *= 0.02  # 1.2 cm wide: the tilt across it is not determined
    assert np.isnan(robust_plane_normal(strip, min_spread_m=0.02)).all()
