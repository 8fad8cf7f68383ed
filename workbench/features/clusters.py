"""Obstacle clusters: DBSCAN on the non-ground points, and their refinement by local height."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from workbench.core.errors import FeatureError
from workbench.features.pointcloud import as_points

__all__ = ["GROUND", "cluster_obstacles", "refine_by_height"]

#: Label of ground points (and of non-ground points DBSCAN leaves unclustered).
GROUND = -1

# A ground point must rise this many thresholds above the local plane to join a cluster inside its
# footprint / in the ring around it (a cluster's own points stay above one threshold): thousands of
# ground points lie in a footprint, and one noise outlier that joins stretches the box.
_JOIN = 2.0
_JOIN_RING = 4.0
_MAX_ROUNDS = 4


def cluster_obstacles(xyz: npt.ArrayLike, is_ground: npt.ArrayLike, *, eps_m: float = 0.5,
                      min_points: int = 5) -> npt.NDArray[np.int64]:
    """DBSCAN on the non-ground points only.

    ``xyz`` (N, 3) metres, ``is_ground`` bool (N,). Returns labels (N,) int64: cluster ids 0..K-1
    numbered by their first point in input order, :data:`GROUND` (-1) for ground points and for
    non-ground points that join no cluster. Clustering the whole frame is never needed and costs
    hundreds of times more (dense ground neighbourhoods).

    A compiled grid DBSCAN gives scikit-learn's labels (``DBSCAN(algorithm="ball_tree")``; the tests
    compare them): neighbours within ``eps_m`` inclusive, the point itself counted towards
    ``min_points``, and a border point reachable from two clusters joins the one scikit-learn expands
    first (the one holding the lowest-indexed core point).
    """
    from workbench.features import _compiled

    pts = as_points(xyz)
    ground = np.asarray(is_ground, dtype=bool)
    if ground.shape != (len(pts),):
        raise FeatureError(f"is_ground must have shape ({len(pts)},); got {ground.shape}")
    if not eps_m > 0 or min_points < 1:
        raise FeatureError(f"DBSCAN needs eps_m > 0 and min_points >= 1; got {eps_m!r}, {min_points!r}")
    labels = np.full(len(pts), GROUND, dtype=np.int64)
    idx = np.flatnonzero(~ground)
    if len(idx) < min_points:
        return labels
    sub = np.ascontiguousarray(pts[idx])
    try:
        raw = _compiled.dbscan_labels(sub, float(eps_m), int(min_points), _compiled.dense_cells(len(sub)))
    except ValueError as err:
        raise FeatureError("cluster_obstacles needs finite points") from err
    except OverflowError as err:
        raise FeatureError(f"cluster_obstacles: the points span too many cells of {eps_m!r} m") from err
    # renumber by first appearance so ids follow the point order, not the expansion order
    found = raw >= 0
    _, first, inv = np.unique(raw[found], return_index=True, return_inverse=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    labels[idx[found]] = rank[inv]
    return labels


def _ring_plane(x: npt.NDArray[np.float64], y: npt.NDArray[np.float64], z: npt.NDArray[np.float64],
                up: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.float64], float] | None:
    """Robust plane ``z = a + b x + c y`` through ring points and the robust sigma (m) of its
    residuals; ``None`` when the ring cannot hold a plane.

    Starts from the plane with normal ``up`` at the ring's median level (a rock top reaching into
    the ring is a minority on one side and would tilt a plain least-squares start), then refits by
    least squares without the points more than 3 robust sigmas (at least 1 cm) off."""
    from workbench.features import _compiled

    if len(z) < 3:
        return None
    u, v, w, keep, mx, my, mz = _compiled.ring_levels(np.ascontiguousarray(x), np.ascontiguousarray(y),
                                                      np.ascontiguousarray(z), np.ascontiguousarray(up))
    coef = np.zeros(3)
    sigma = 0.0
    for _ in range(3):
        normal_eq, rhs = _compiled.ring_normal_equations(u, v, w, keep)
        if np.linalg.cond(normal_eq) > 1e12:
            return None  # the ring is a line or a point: no plane
        coef = np.asarray(np.linalg.solve(normal_eq, rhs), dtype=np.float64)
        sigma, new_keep, count, same = _compiled.ring_inliers(u, v, w, keep, coef)
        if count < 3 or same:
            break
        keep = new_keep
    return np.array([mz + coef[0] - coef[1] * mx - coef[2] * my, coef[1], coef[2]]), sigma


def _box_of(x: npt.NDArray[np.float64], y: npt.NDArray[np.float64],
            margin_m: float) -> tuple[float, float, float, float]:
    return (float(x.min()) - margin_m, float(x.max()) + margin_m, float(y.min()) - margin_m,
            float(y.max()) + margin_m)


def _within(x: npt.NDArray[np.float64], y: npt.NDArray[np.float64], box: tuple[float, float, float, float],
            grow: float = 0.0) -> npt.NDArray[np.bool_]:
    x0, x1, y0, y1 = box
    inside: npt.NDArray[np.bool_] = ((x >= x0 - grow) & (x <= x1 + grow) & (y >= y0 - grow)
                                     & (y <= y1 + grow))
    return inside


def refine_by_height(xyz: npt.ArrayLike, labels: npt.ArrayLike, *, height_m: float, ring_m: float = 0.3,
                     margin_m: float = 0.05,
                     ground_normal: npt.ArrayLike = (0.0, 0.0, 1.0)) -> npt.NDArray[np.int64]:
    """Let the height above the local ground decide each cluster's extent.

    Normals alone label a rock's flat top (or a face tilted less than the ground threshold) as
    ground, and the ground at a rock's foot as rock (its neighbourhood straddles both). For each
    cluster: the local ground is a robust least-squares plane through the ground points in a ring
    ``ring_m`` wide around the cluster's x-y footprint (grown by ``margin_m``; the fit starts from
    ``ground_normal``, the frame's median normal), and the threshold is
    ``h = max(height_m, 3 sigma)`` with sigma the robust spread of the ring about that plane (depth
    noise and terrain roughness, so the threshold adapts to range and terrain). Inside the
    footprint, ground and cluster points more than ``h`` above the plane (along its normal) become
    the cluster and the cluster's other points become ground; in the ring, ground points more than
    ``4 h`` above it join the cluster too (the far part of a rock's top is seen by a few
    grazing scan lines beyond the footprint of its steep faces), and the footprint is re-derived
    and the step repeated (up to 4 rounds, with the first ring's plane) until it settles. Ground points
    joining inside the footprint need ``2 h``: thousands lie there, and a single noise outlier would
    stretch the box. Points of other clusters are left alone; a cluster with no ground ring is
    unchanged, one with no point above ``h`` disappears (ids are not renumbered).

    ``xyz`` (N, 3) metres in the gravity-aligned frame; ``labels`` (N,) as from
    :func:`cluster_obstacles`. Returns new labels (N,) int64.
    """
    from workbench.features import _compiled

    pts = np.ascontiguousarray(as_points(xyz))
    lab = np.array(labels, dtype=np.int64, copy=True)
    if lab.shape != (len(pts),):
        raise FeatureError(f"labels must have shape ({len(pts)},); got {lab.shape}")
    up = np.asarray(ground_normal, dtype=np.float64).reshape(3)
    up = up / np.linalg.norm(up)

    def window_of(box: tuple[float, float, float, float]) -> tuple[npt.NDArray[np.int64],
                                                                   npt.NDArray[np.float64]]:
        # the points within ring_m of the footprint (as _within(x, y, box, ring_m) selects them)
        x0, x1, y0, y1 = box
        idx = _compiled.box_indices(pts, x0 - ring_m, x1 + ring_m, y0 - ring_m, y1 + ring_m)
        return idx, np.ascontiguousarray(pts[idx].T)

    # a cluster's refinement moves only its own points and ground points, so every cluster's
    # members can be listed up front
    in_cluster = np.flatnonzero(lab >= 0)
    by_label = in_cluster[np.argsort(lab[in_cluster], kind="stable")]
    ids, starts = np.unique(lab[by_label], return_index=True)
    ends = np.r_[starts[1:], len(by_label)] if len(starts) else starts
    for c, s, e in zip(ids, starts, ends, strict=True):
        members = by_label[s:e]
        footprint = _box_of(pts[members, 0], pts[members, 1], margin_m)
        window, (wx, wy, wz) = window_of(footprint)
        ring = (lab[window] == GROUND) & ~_within(wx, wy, footprint)  # the first ring fixes the plane
        fit = _ring_plane(wx[ring], wy[ring], wz[ring], up)
        if fit is None:
            continue
        plane, sigma = fit
        thr = max(height_m, 3.0 * sigma)
        tilt = float(np.sqrt(1.0 + plane[1] ** 2 + plane[2] ** 2))
        # the rounds, compiled: growth moves the footprint, so repeat until it settles
        _compiled.grow_cluster(pts, lab, members, window, np.array(footprint), ring_m, margin_m, plane,
                               tilt, thr, int(c), GROUND, _JOIN, _JOIN_RING, _MAX_ROUNDS)
    return lab
