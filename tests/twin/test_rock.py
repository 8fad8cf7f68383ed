"""Rock shapes of the twin: outward faces, clear errors, vertices about the true centroid."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.core import SimError
from workbench.twin import box_rock, hull_rock


def test_faces_point_outward_so_the_volume_is_positive() -> None:
    box = box_rock("b", (0.1, 0.2, 0.3), 5.0)
    assert box.volume_m3 == pytest.approx(0.2 * 0.4 * 0.6)
    v = box.vertices_m
    a, b, c = v[box.faces[:, 0]], v[box.faces[:, 1]], v[box.faces[:, 2]]
    outward = np.einsum("ij,ij->i", np.cross(b - a, c - a), a)
    assert np.all(outward > 0)


def test_a_hull_of_too_few_points_is_a_clear_error() -> None:
    with pytest.raises(SimError, match="convex hull"):
        hull_rock("flat", [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], 1.0)


def test_hull_vertices_are_centred_on_the_true_volume_centroid() -> None:
    # regression: the centroid once counted the hull's inner point twice (off by ~2 cm on rocks)
    corners = np.array([[x, y, z] for x in (1.0, 3.0) for y in (2.0, 3.0) for z in (5.0, 9.0)])
    rock = hull_rock("box", corners, 1.0)
    np.testing.assert_allclose(np.sort(rock.vertices_m, axis=0), np.sort(corners - [2.0, 2.5, 7.0], axis=0),
                               atol=1e-12)
    # an asymmetric tetrahedron: the centroid is the mean of its four vertices
    tet = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 6.0]])
    np.testing.assert_allclose(hull_rock("tet", tet, 1.0).vertices_m.mean(axis=0), 0.0, atol=1e-12)
    # re-hulling a rock's own vertices does not move them
    again = hull_rock("again", rock.vertices_m, 1.0)
    np.testing.assert_allclose(np.sort(again.vertices_m, axis=0), np.sort(rock.vertices_m, axis=0),
                               atol=1e-12)
