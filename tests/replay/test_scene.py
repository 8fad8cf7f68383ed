"""Twins from a cloud: the ground plane's slope and the rock closed down to it."""

from __future__ import annotations

import numpy as np

from workbench.replay import ReplayParams, fit_local_plane, twin_from_cloud


def _tilted_scene(slope: float) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(1)
    xy = rng.uniform(-0.6, 0.6, size=(4000, 2))
    z = np.tan(slope) * xy[:, 0] + rng.normal(scale=0.002, size=len(xy))
    ground = np.column_stack([xy, z])
    cap = rng.normal(size=(600, 3))
    cap /= np.linalg.norm(cap, axis=1, keepdims=True)
    cap = cap[cap[:, 0] < 0.2] * 0.1 + [0.0, 0.0, 0.1]  # the near side of a 10 cm sphere resting on it
    pts = np.vstack([ground, cap])
    labels = np.r_[np.full(len(ground), -1), np.zeros(len(cap))].astype(np.int32)
    return pts, labels


def test_the_local_plane_recovers_the_slope_within_half_a_degree() -> None:
    pts, labels = _tilted_scene(np.radians(12.0))
    spec = twin_from_cloud(pts, labels, 0, ReplayParams())
    assert abs(np.degrees(spec.slope_rad) - 12.0) < 0.5


def test_the_rock_reaches_down_to_the_plane_and_rests_above_it() -> None:
    pts, labels = _tilted_scene(0.0)
    spec = twin_from_cloud(pts, labels, 0, ReplayParams())
    bottom = (spec.rock.vertices_m + spec.position_m) @ spec.normal
    assert 0.0 < bottom.min() < 0.01


def test_an_unlabelled_rock_gets_the_mass_of_its_size_class() -> None:
    pts, labels = _tilted_scene(0.0)
    params = ReplayParams(mass_from_truth=False)
    spec = twin_from_cloud(pts, labels, 0, params)
    assert spec.mass_source == "size_class"
    assert spec.rock.mass_kg == params.mass_for_volume(spec.volume_m3)


def test_the_plane_fit_ignores_outliers() -> None:
    rng = np.random.default_rng(2)
    xy = rng.uniform(-1, 1, size=(500, 2))
    pts = np.column_stack([xy, np.zeros(500)])
    pts[:20, 2] = 0.3
    _, normal = fit_local_plane(pts)
    assert normal[2] > 0.9999
