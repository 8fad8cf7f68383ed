"""DBSCAN on non-ground points and the height refinement of clusters."""

from __future__ import annotations

import numpy as np

from workbench.features import cluster_obstacles, refine_by_height
from workbench.features.clusters import GROUND


def _grid(x0: float, x1: float, y0: float, y1: float, z: float, step: float) -> np.ndarray:
    xs, ys = np.meshgrid(np.arange(x0, x1, step), np.arange(y0, y1, step))
    return np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, z)], axis=1)


def test_ground_points_are_never_clustered_and_far_groups_are_separate_clusters() -> None:
    rng = np.random.default_rng(0)
    a = rng.uniform([1.0, -0.1, 0.0], [1.2, 0.1, 0.2], size=(30, 3))
    b = rng.uniform([2.5, 1.0, 0.0], [2.7, 1.2, 0.2], size=(30, 3))
    ground = _grid(0.0, 3.0, -1.0, 1.5, 0.0, 0.1)
    pts = np.vstack([a, b, ground])
    is_ground = np.r_[np.zeros(60, bool), np.ones(len(ground), bool)]
    labels = cluster_obstacles(pts, is_ground, eps_m=0.5, min_points=5)
    assert (labels[60:] == GROUND).all()
    assert set(labels[:30]) == {0}
    assert set(labels[30:60]) == {1}


def test_cluster_ids_follow_the_order_of_their_first_point() -> None:
    rng = np.random.default_rng(1)
    a = rng.uniform(0, 0.1, size=(10, 3))
    b = rng.uniform(5, 5.1, size=(10, 3))
    labels = cluster_obstacles(np.vstack([b, a]), np.zeros(20, bool), eps_m=0.5, min_points=5)
    assert labels[0] == 0
    assert labels[-1] == 1


def test_isolated_non_ground_points_count_as_ground() -> None:
    pts = np.array([[0.0, 0, 0], [3.0, 0, 0], [6.0, 0, 0]])
    assert (cluster_obstacles(pts, np.zeros(3, bool), eps_m=0.5, min_points=2) == GROUND).all()


def _box_on_ground() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 0.4 x 0.4 x 0.2 m box on flat ground at z = -0.3: (points, is_top, is_side)."""
    step = 0.02
    ground = _grid(0.5, 2.5, -1.0, 1.0, -0.3, step)
    ground = ground[~((np.abs(ground[:, 0] - 1.5) <= 0.2) & (np.abs(ground[:, 1]) <= 0.2))]
    top = _grid(1.3, 1.7, -0.2, 0.2, -0.1, step)
    zs = np.arange(-0.3, -0.1, step)
    ys = np.arange(-0.2, 0.2, step)
    yy, zz = np.meshgrid(ys, zs)
    front = np.stack([np.full(yy.size, 1.3), yy.ravel(), zz.ravel()], axis=1)
    pts = np.vstack([ground, top, front])
    is_top = np.r_[np.zeros(len(ground), bool), np.ones(len(top), bool), np.zeros(len(front), bool)]
    is_side = np.r_[np.zeros(len(ground) + len(top), bool), np.ones(len(front), bool)]
    return pts, is_top, is_side


def test_refinement_gives_a_box_its_flat_top_and_drops_its_skirt_of_ground() -> None:
    pts, is_top, is_side = _box_on_ground()
    labels = np.full(len(pts), GROUND)
    # what normals do: the steep face and a skirt of ground in front of it are "obstacle", the top is not
    skirt = (~is_top & ~is_side & (pts[:, 0] > 1.2) & (pts[:, 0] < 1.3) & (np.abs(pts[:, 1]) < 0.2))
    labels[is_side | skirt] = 0
    refined = refine_by_height(pts, labels, height_m=0.005, margin_m=0.03)
    assert (refined[is_top] == 0).all()
    assert (refined[skirt] == GROUND).all()
    assert (refined[is_side & (pts[:, 2] > -0.29)] == 0).all()


def test_a_cluster_without_height_disappears() -> None:
    ground = _grid(0.0, 2.0, -1.0, 1.0, 0.0, 0.05)
    labels = np.full(len(ground), GROUND)
    labels[(np.abs(ground[:, 0] - 1.0) < 0.1) & (np.abs(ground[:, 1]) < 0.1)] = 0
    assert (refine_by_height(ground, labels, height_m=0.005) == GROUND).all()
