"""Normals: closed-form eigenvectors, the grid and k-NN neighbourhoods, orientation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.features import estimate_normals, smallest_eigenvectors
from workbench.features.normals import grid_half_width


def _tilted_plane(n: int, normal: np.ndarray, noise: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    normal = normal / np.linalg.norm(normal)
    u = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    ab = rng.uniform(-1.0, 1.0, size=(n, 2))
    return ab[:, :1] * u + ab[:, 1:] * v + rng.normal(0, noise, size=(n, 1)) * normal + [2.0, 0.0, -0.3]


def test_closed_form_eigenvectors_match_lapack() -> None:
    rng = np.random.default_rng(1)
    a = rng.normal(size=(500, 3, 3))
    cov = a @ a.transpose(0, 2, 1)
    ref = np.linalg.eigh(cov)[1][:, :, 0]
    got = smallest_eigenvectors(cov)
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", got, ref)), 1.0, atol=1e-9)


def test_degenerate_neighbourhoods_have_no_normal() -> None:
    line = np.zeros((2, 3, 3))
    line[0, 0, 0] = 1.0  # a line: two zero eigenvalues
    assert np.isnan(smallest_eigenvectors(line)).all()


@pytest.mark.parametrize("method", ["grid", "knn"])
def test_normals_of_a_noisy_tilted_plane_are_its_normal(method: str) -> None:
    normal = np.array([-0.3, 0.2, 1.0])
    pts = _tilted_plane(4000, normal, noise=0.003)
    got = estimate_normals(pts, method=method, cell_m=0.03)  # type: ignore[arg-type]
    err_deg = np.degrees(np.arccos(np.clip(got @ (normal / np.linalg.norm(normal)), -1, 1)))
    assert np.nanmedian(err_deg) < 2.0
    assert np.nanpercentile(err_deg, 95) < 5.0
    assert np.isfinite(got).all(axis=1).mean() > 0.99


def test_normals_point_up_or_to_the_sensor() -> None:
    pts = _tilted_plane(2000, np.array([1.0, 0.0, 0.2]), noise=0.0)  # nearly vertical wall
    up = estimate_normals(pts, orient="up")
    assert (up[:, 2] >= 0).all()
    sensor = (-5.0, 0.0, 0.0)
    towards = estimate_normals(pts, orient="sensor", sensor_origin=sensor)
    assert (np.einsum("ij,ij->i", towards, np.asarray(sensor) - pts) > 0).all()


def test_the_grid_block_stands_for_k_neighbours_within_the_radius() -> None:
    assert grid_half_width(30, 0.2, 0.03) == 2  # 5 x 5 cells on a plane: about 30 neighbours
    assert grid_half_width(30, 0.05, 0.03) == 1  # the radius caps it
    assert grid_half_width(9, 0.2, 0.03) == 1


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_normals_do_not_depend_on_point_order(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pts = np.vstack([_tilted_plane(500, np.array([0.1, 0.0, 1.0]), 0.005, seed),
                     rng.uniform([1.5, -0.2, -0.3], [1.8, 0.2, 0.0], size=(200, 3))])
    perm = rng.permutation(len(pts))
    a = estimate_normals(pts)
    b = estimate_normals(pts[perm])
    # only summation order differs; the blob's nearly isotropic neighbourhoods have eigenvalue gaps
    # small enough for that rounding to move a normal by ~1e-6 (seed 96), a wrong order moves it by ~1
    np.testing.assert_allclose(b, a[perm], atol=1e-4)
