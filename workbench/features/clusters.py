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
    """DBSCAN (scikit-learn, ball tree) on the non-ground points only.

    ``xyz`` (N, 3) metres, ``is_ground`` bool (N,). Returns labels (N,) int64: cluster ids 0..K-1
    numbered by their first point in input order, :data:`GROUND` (-1) for ground points and for
    non-ground points that join no cluster. Clustering the whole frame is never needed and costs
    hundreds of times more (dense ground neighbourhoods).
    """
    from sklearn.cluster import DBSCAN

    pts = as_points(xyz)
    ground = np.asarray(is_ground, dtype=bool)
    if ground.shape != (len(pts),):
        raise FeatureError(f"is_ground must have shape ({len(pts)},); got {ground.shape}")
    labels = np.full(len(pts), GROUND, dtype=np.int64)
    idx = np.flatnonzero(~ground)
    if len(idx) < min_points:
        return labels
    raw = DBSCAN(eps=eps_m, min_samples=min_points, algorithm="ball_tree").fit_predict(pts[idx])
    # renumber by first appearance so ids follow the point order, not scikit-learn's internals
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
    if len(z) < 3:
        return None
    mx, my, mz = float(x.mean()), float(y.mean()), float(z.mean())
    u, v, w = x - mx, y - my, z - mz
    level = u * up[0] + v * up[1] + w * up[2]
    dev = np.abs(level - float(np.median(level)))
    keep = dev <= max(3 * 1.4826 * float(np.median(dev)), 0.01)
    coef = np.zeros(3)
    sigma = 0.0
    for _ in range(3):
        uk, vk, wk = u[keep], v[keep], w[keep]
        su, sv = float(uk.sum()), float(vk.sum())
        normal_eq = np.array([[len(uk), su, sv], [su, uk @ uk, uk @ vk], [sv, uk @ vk, vk @ vk]])
        if np.linalg.cond(normal_eq) > 1e12:
            return None  # the ring is a line or a point: no plane
        coef = np.linalg.solve(normal_eq, np.array([wk.sum(), uk @ wk, vk @ wk]))
        res = w - (coef[0] + coef[1] * u + coef[2] * v)
        sigma = 1.4826 * float(np.median(np.abs(res[keep])))
        new_keep = np.abs(res) <= max(3 * sigma, 0.01)
        if new_keep.sum() < 3 or np.array_equal(new_keep, keep):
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
    pts = as_points(xyz)
    lab = np.array(labels, dtype=np.int64, copy=True)
    if lab.shape != (len(pts),):
        raise FeatureError(f"labels must have shape ({len(pts)},); got {lab.shape}")
    up = np.asarray(ground_normal, dtype=np.float64).reshape(3)
    up = up / np.linalg.norm(up)
    x, y, z = (np.ascontiguousarray(pts[:, a]) for a in range(3))
    for c in np.unique(lab[lab >= 0]):
        members = np.flatnonzero(lab == c)
        if len(members) == 0:
            continue
        footprint = _box_of(x[members], y[members], margin_m)
        window = np.flatnonzero(_within(x, y, footprint, ring_m))
        ring = window[(lab[window] == GROUND) & ~_within(x[window], y[window], footprint)]
        fit = _ring_plane(x[ring], y[ring], z[ring], up)
        if fit is None:
            continue
        plane, sigma = fit
        thr = max(height_m, 3.0 * sigma)
        tilt = float(np.sqrt(1.0 + plane[1] ** 2 + plane[2] ** 2))
        for _ in range(_MAX_ROUNDS):  # growth moves the footprint: repeat until it settles
            wx, wy, wl = x[window], y[window], lab[window]
            height = (z[window] - (plane[0] + plane[1] * wx + plane[2] * wy)) / tilt
            inside = _within(wx, wy, footprint)
            ground = wl == GROUND
            keep = np.where(inside, ((wl == c) & (height > thr)) | (ground & (height > _JOIN * thr)),
                            ground & (height > _JOIN_RING * thr))
            lab[members] = GROUND
            members = window[keep]
            lab[members] = c
            if len(members) == 0:
                break
            grown = _box_of(x[members], y[members], margin_m)
            if grown == footprint:
                break
            footprint = grown
            window = np.flatnonzero(_within(x, y, footprint, ring_m))
    return lab
