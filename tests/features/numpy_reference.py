"""The numpy formulation the compiled kernels replaced, kept as the reference they are tested against.

A frozen copy of the pure-numpy code of ``workbench.features`` before its loops were compiled with
numba (crop, voxel filter, grid normals and their closed-form eigenvectors, ground test, DBSCAN by
scikit-learn, height refinement, the robust surface plane and the frame pipeline's glue). Stages
that were not rewritten are imported from the package. ``tests/features/test_compiled.py`` checks
that the package gives the same answers (identical voxels, labels and clusters; normals and features
equal within float rounding).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from workbench.core.errors import FeatureError
from workbench.features import (
    Box,
    FeatureConfig,
    FrameFeatures,
    GroundSegmentation,
    ObstacleFeatures,
    VoxelGrid,
    as_points,
    bounding_box,
    fit_ellipsoid,
    mean_normal,
    plane_normal,
    select_target,
    surface_normal_angles,
    surface_points,
    vpp_class,
    vpp_score,
)
from workbench.features.clusters import _JOIN, _JOIN_RING, _MAX_ROUNDS, GROUND, _box_of, _within
from workbench.features.frame import (
    LABEL_GROUND,
    LABEL_OUTSIDE,
    LABEL_REJECTED,
    _member_centroids,
)
from workbench.features.normals import NormalMethod, NormalOrientation, grid_half_width
from workbench.features.surface import _up

_DENSE_VOXEL_CELLS_MAX = 16_000_000
_DENSE_NORMAL_CELLS_MAX = 64_000_000


def crop_points(xyz: npt.ArrayLike, x_m: tuple[float, float], y_m: tuple[float, float],
                z_m: tuple[float, float]) -> npt.NDArray[np.bool_]:
    """Boolean mask (N,) of the finite points inside the closed box ``x_m x y_m x z_m`` (metres)."""
    pts = as_points(xyz)
    x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
    mask: npt.NDArray[np.bool_] = ((x >= x_m[0]) & (x <= x_m[1]) & (y >= y_m[0]) & (y <= y_m[1])
                                   & (z >= z_m[0]) & (z <= z_m[1]))
    return mask  # NaN compares false, so non-finite points are dropped too


def voxel_downsample(xyz: npt.ArrayLike, voxel_m: float) -> VoxelGrid:
    """Replace the points in each cubic voxel of side ``voxel_m`` (metres) by their mean.

    Voxels are anchored at the frame origin (``floor(p / voxel_m)``). ``xyz`` (N, 3) must be finite.
    Runs in O(N) with a dense occupancy table when the occupied extent is small enough, otherwise
    by sorting; both give the same result.
    """
    pts = as_points(xyz)
    if not voxel_m > 0:
        raise FeatureError(f"voxel_m must be > 0; got {voxel_m!r}")
    n = pts.shape[0]
    if n == 0:
        empty = np.zeros((0, 3))
        return VoxelGrid(voxel_m, empty, np.zeros(0, np.int64), np.zeros((0, 3), np.int64),
                         np.zeros(0, np.int64))
    if not np.isfinite(pts.sum()) and not np.isfinite(pts).all():
        raise FeatureError("voxel_downsample needs finite points; crop or mask NaN/inf points first")
    cols = np.ascontiguousarray(pts.T)  # per-axis reductions are much faster on contiguous rows
    ijk = np.floor(cols * (1.0 / voxel_m)).astype(np.int64)
    lo = ijk.min(axis=1)
    rel = ijk - lo[:, None]
    dims = rel.max(axis=1) + 1
    flat = (rel[0] * dims[1] + rel[1]) * dims[2] + rel[2]
    n_cells = int(dims[0]) * int(dims[1]) * int(dims[2])
    if n_cells <= min(_DENSE_VOXEL_CELLS_MAX, 16 * n):  # a sparse table costs more than sorting
        counts_all = np.bincount(flat, minlength=n_cells)
        occupied = np.flatnonzero(counts_all)
        remap = np.empty(n_cells, dtype=np.int64)
        remap[occupied] = np.arange(occupied.size)
        inverse = remap[flat]
        counts = counts_all[occupied]
    else:
        occupied, inverse, counts = np.unique(flat, return_inverse=True, return_counts=True)
    m = occupied.size
    sums = np.stack([np.bincount(inverse, weights=cols[a], minlength=m) for a in range(3)], axis=1)
    centroids = sums / counts[:, None]
    occ_rel = np.stack([occupied // (dims[1] * dims[2]), (occupied // dims[2]) % dims[1],
                        occupied % dims[2]], axis=1)
    return VoxelGrid(float(voxel_m), centroids, counts.astype(np.int64), occ_rel + lo,
                     inverse.astype(np.int64))


def smallest_eigenvectors(cov: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Unit eigenvectors (M, 3) of the smallest eigenvalue of symmetric matrices ``cov`` (M, 3, 3).

    Closed form: eigenvalues by the trigonometric method, the eigenvector as the longest cross
    product of two rows of ``cov - lambda I``. Rows that are degenerate (isotropic, or a line with
    no unique normal) come back as NaN.
    """
    a = np.asarray(cov, dtype=np.float64)
    scale = np.abs(a).reshape(len(a), -1).max(axis=1)
    safe = np.where(scale > 0, scale, 1.0)
    a = a / safe[:, None, None]
    a00, a11, a22 = a[:, 0, 0], a[:, 1, 1], a[:, 2, 2]
    a01, a02, a12 = a[:, 0, 1], a[:, 0, 2], a[:, 1, 2]
    q = (a00 + a11 + a22) / 3
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p = np.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2 * p1) / 6)
    psafe = np.where(p > 0, p, 1.0)
    det_b = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02)
             + a02 * (a01 * a12 - b11 * a02)) / psafe**3
    phi = np.arccos(np.clip(det_b / 2, -1.0, 1.0)) / 3
    lam = q + 2 * p * np.cos(phi + 2 * math.pi / 3)  # the smallest of the three
    r0 = np.stack([a00 - lam, a01, a02], axis=1)
    r1 = np.stack([a01, a11 - lam, a12], axis=1)
    r2 = np.stack([a02, a12, a22 - lam], axis=1)
    c = np.stack([np.cross(r0, r1), np.cross(r0, r2), np.cross(r1, r2)], axis=1)  # (M, 3, 3)
    norms = np.einsum("mij,mij->mi", c, c)
    best = np.argmax(norms, axis=1)
    rows = np.arange(len(a))
    v = c[rows, best]
    n = np.sqrt(norms[rows, best])
    # a unique smallest direction needs a clear gap below the middle eigenvalue (the trigonometric
    # form loses precision near a repeated root: arccos is steep next to 1)
    lam_mid = q - 2 * p * np.cos(phi + math.pi / 3)
    ok = (scale > 0) & (p > 1e-12) & (lam_mid - lam > 1e-6) & (n > 1e-18)
    out = np.full((len(a), 3), np.nan)
    out[ok] = v[ok] / n[ok, None]
    return out


def _covariances(moments: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Covariance matrices (M, 3, 3) and counts (M,) from summed moments (M, 10):
    n, sx, sy, sz, sxx, sxy, sxz, syy, syz, szz."""
    n = moments[:, 0]
    nsafe = np.where(n > 0, n, 1.0)
    mx, my, mz = moments[:, 1] / nsafe, moments[:, 2] / nsafe, moments[:, 3] / nsafe
    cxx = moments[:, 4] / nsafe - mx * mx
    cxy = moments[:, 5] / nsafe - mx * my
    cxz = moments[:, 6] / nsafe - mx * mz
    cyy = moments[:, 7] / nsafe - my * my
    cyz = moments[:, 8] / nsafe - my * mz
    czz = moments[:, 9] / nsafe - mz * mz
    cov = np.stack([cxx, cxy, cxz, cxy, cyy, cyz, cxz, cyz, czz], axis=1).reshape(-1, 3, 3)
    return cov, n


def _point_moments(q: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    x, y, z = q[:, 0], q[:, 1], q[:, 2]
    return np.stack([np.ones(len(q)), x, y, z, x * x, x * y, x * z, y * y, y * z, z * z], axis=1)


def _box_sums(cells: npt.NDArray[np.int64], cell_mom: npt.NDArray[np.float64], dims: npt.NDArray[np.int64],
              w: int) -> npt.NDArray[np.float64]:
    """Sum of ``cell_mom`` rows over the (2w+1)^3 block around each occupied cell.

    ``cells``: sorted flat indices of the occupied cells in a grid of shape ``dims`` padded by 2w on
    every side; ``cell_mom``: (M + 1, C) with a zero last row. The block sum is separable: sum along
    z on the cells within w of an occupied cell in x and y, then along y on those within w in x,
    then along x on the occupied cells: 3 (2w+1) gathers instead of (2w+1)^3.
    """
    n_cells = int(dims[0]) * int(dims[1]) * int(dims[2])
    strides = (int(dims[1]) * int(dims[2]), int(dims[2]), 1)
    taps = np.arange(-w, w + 1)
    mark = np.zeros(n_cells, dtype=bool)

    def dilate(keys: npt.NDArray[np.int64], stride: int) -> npt.NDArray[np.int64]:
        for t in taps:
            mark[keys + t * stride] = True
        out = np.flatnonzero(mark)
        mark[out] = False
        return out

    with_x = dilate(cells, strides[0])
    with_xy = dilate(with_x, strides[1])
    table = np.full(n_cells, -1, dtype=np.int32)  # -1 picks the zero row appended to each level
    src_keys, src = cells, cell_mom
    for keys, stride in ((with_xy, strides[2]), (with_x, strides[1]), (cells, strides[0])):
        table[src_keys] = np.arange(len(src_keys), dtype=np.int32)
        out = np.zeros((len(keys) + 1, src.shape[1]))
        body = out[:-1]
        for t in taps:
            body += src[table[keys + t * stride]]
        table[src_keys] = -1
        src_keys, src = keys, out
    return src[:-1]


def _grid_normals(pts: npt.NDArray[np.float64], cell_m: float, w: int) -> npt.NDArray[np.float64]:
    centre = pts.mean(axis=0)
    q = pts - centre  # small coordinates keep the moment sums well conditioned
    cols = np.ascontiguousarray(pts.T)
    ijk = np.floor(cols * (1.0 / cell_m)).astype(np.int64)
    pad = 2 * w
    lo = ijk.min(axis=1) - pad
    rel = ijk - lo[:, None]
    dims = rel.max(axis=1) + pad + 1
    flat = (rel[0] * dims[1] + rel[1]) * dims[2] + rel[2]
    n_cells = int(dims[0]) * int(dims[1]) * int(dims[2])
    # one moment row per occupied cell, cells in key order (input order does not matter)
    pm = _point_moments(q)
    if len(flat) > 1 and bool(np.all(flat[1:] > flat[:-1])):
        # one point per cell, already in key order (a voxel grid's centroids with cell = voxel)
        cells, inverse = flat, np.arange(len(flat))
        cell_mom = np.vstack([pm, np.zeros((1, 10))])
    else:
        cells, inverse = np.unique(flat, return_inverse=True)
        cell_mom = np.zeros((cells.size + 1, 10))  # last row stays zero: the "empty cell" entry
        for ch in range(10):
            cell_mom[:-1, ch] = np.bincount(inverse, weights=pm[:, ch], minlength=cells.size)
    m = cells.size
    if n_cells <= _DENSE_NORMAL_CELLS_MAX:
        acc = _box_sums(cells, cell_mom, dims, w)
    else:  # huge extents: look every block cell up in the sorted key array
        acc = np.zeros((m, 10))
        for a in range(-w, w + 1):
            for b in range(-w, w + 1):
                for c in range(-w, w + 1):
                    keys = cells + (a * dims[1] + b) * dims[2] + c
                    pos = np.minimum(np.searchsorted(cells, keys), m - 1)
                    acc += cell_mom[np.where(cells[pos] == keys, pos, m)]
    cov, count = _covariances(acc)
    normals = smallest_eigenvectors(cov)
    normals[count < 3] = np.nan
    return normals[inverse]


def _knn_normals(pts: npt.NDArray[np.float64], k: int, radius_m: float) -> npt.NDArray[np.float64]:
    from scipy.spatial import cKDTree

    n = len(pts)
    kk = min(k, n)
    tree = cKDTree(pts)
    _, idx = tree.query(pts, k=kk, distance_upper_bound=radius_m)
    idx = np.asarray(idx).reshape(n, kk)
    valid = idx < n
    centre = pts.mean(axis=0)
    q = np.vstack([pts - centre, np.zeros((1, 3))])
    nb = q[idx]  # (n, k, 3); missing neighbours index the zero row
    count = valid.sum(axis=1).astype(np.float64)
    csafe = np.where(count > 0, count, 1.0)
    mean = nb.sum(axis=1) / csafe[:, None]
    second = np.einsum("nki,nkj->nij", nb, nb) / csafe[:, None, None]
    cov = second - mean[:, :, None] * mean[:, None, :]
    normals = smallest_eigenvectors(cov)
    normals[count < 3] = np.nan
    return normals


def estimate_normals(xyz: npt.ArrayLike, *, k: int = 30, radius_m: float = 0.2,
                     method: NormalMethod = "grid", cell_m: float = 0.03,
                     orient: NormalOrientation = "up",
                     sensor_origin: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> npt.NDArray[np.float64]:
    """Unit normals (N, 3) of the points ``xyz`` (N, 3, metres); NaN where undefined.

    ``method`` picks the neighbourhood (see the module docstring): ``"knn"`` is the ``k`` nearest
    within ``radius_m``; ``"grid"`` the block of ``cell_m`` cells standing for it. ``orient="up"``
    makes every normal point to +z (the gravity-aligned frame's up); ``"sensor"`` points it towards
    ``sensor_origin``. The result does not depend on the order of the points.
    """
    pts = as_points(xyz)
    if k < 3:
        raise FeatureError(f"normals need k >= 3 neighbours; got {k}")
    if not radius_m > 0 or not cell_m > 0:
        raise FeatureError(f"radius_m and cell_m must be > 0; got {radius_m!r}, {cell_m!r}")
    if len(pts) == 0:
        return np.zeros((0, 3))
    if method == "grid":
        normals = _grid_normals(pts, cell_m, grid_half_width(k, radius_m, cell_m))
    elif method == "knn":
        normals = _knn_normals(pts, k, radius_m)
    else:
        raise FeatureError(f"unknown normal method {method!r}; use 'grid' or 'knn'")
    if orient == "up":
        flip = normals[:, 2] < 0
    elif orient == "sensor":
        flip = np.einsum("ij,ij->i", normals, np.asarray(sensor_origin) - pts) < 0
    else:
        raise FeatureError(f"unknown normal orientation {orient!r}; use 'up' or 'sensor'")
    normals[flip] *= -1.0
    return normals


def ground_normal(normals: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Median normal (3,) of ``normals`` (N, 3): the component-wise median of the normals flipped to
    point up, normalised. NaN rows are ignored; with no valid normal the answer is +z."""
    n = np.asarray(normals, dtype=np.float64)
    if n.ndim != 2 or n.shape[1] != 3:
        raise FeatureError(f"normals must be an (N, 3) array; got shape {n.shape}")
    valid = np.isfinite(n).all(axis=1)
    if not valid.any():
        return np.array([0.0, 0.0, 1.0])
    v = n[valid]
    v = np.where(v[:, 2:3] < 0, -v, v)
    med = np.median(v, axis=0)
    norm = float(np.linalg.norm(med))
    return med / norm if norm > 0 else np.array([0.0, 0.0, 1.0])


def segment_ground(normals: npt.ArrayLike, cos_threshold: float = 0.85,
                   normal: npt.ArrayLike | None = None) -> GroundSegmentation:
    """Label a point ground when ``|cos(normal, ground normal)| >= cos_threshold``.

    ``normals`` (N, 3) unit vectors (NaN rows are never ground); ``normal`` overrides the ground
    normal (3,), which is otherwise :func:`ground_normal` of ``normals``.
    """
    n = np.asarray(normals, dtype=np.float64)
    g = ground_normal(n) if normal is None else np.asarray(normal, dtype=np.float64)
    if g.shape != (3,) or not np.isfinite(g).all() or np.linalg.norm(g) == 0:
        raise FeatureError(f"ground normal must be a finite non-zero 3-vector; got {g!r}")
    g = g / np.linalg.norm(g)
    if g[2] < 0:
        g = -g
    with np.errstate(invalid="ignore"):
        cos = np.abs(n @ g)
    return GroundSegmentation(is_ground=np.asarray(cos >= cos_threshold), ground_normal=g)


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


def robust_plane_normal(xyz: npt.ArrayLike, *, min_points: int = 3, min_spread_m: float = 0.0,
                        inlier_m: float = 0.02, keep: float = 0.75, steps: int = 4
                        ) -> npt.NDArray[np.float64]:
    """Up-pointing normal (3,) of the least-squares plane through the inliers of ``xyz`` (M, 3); NaN
    when the points cannot carry a plane.

    Ground-labelled points that are not ground (the flat top of a small rock, a pebble) lean a plain
    least-squares plane over by tens of degrees on a small surface. So the plane is first fitted by
    least trimmed squares (``steps`` concentration steps, each refitting the ``keep`` share of points
    closest to the previous plane), then refitted on every point within ``max(inlier_m, 3 * 1.4826 *
    MAD)`` of it (MAD: median absolute residual of the trimmed fit, so noise widens the band). NaN
    when fewer than ``min_points`` points are left, or when they span less than ``min_spread_m``
    (standard deviation) along their second principal axis: a thin strip of ground points (the front
    edge of a rock seen from afar) does not fix the tilt across it.
    """
    pts = as_points(xyz)
    if len(pts) < max(3, min_points):
        return np.full(3, np.nan)

    def fit(sel: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64],
                                                    npt.NDArray[np.float64]]:
        centre = sel.mean(axis=0)
        q = sel - centre
        evals, evecs = np.linalg.eigh(q.T @ q / len(q))
        return centre, evecs[:, 0], evals

    centre, normal, _ = fit(pts)
    h = max(3, math.ceil(keep * len(pts)))
    chosen: npt.NDArray[np.int64] | None = None
    for _ in range(steps):
        resid = np.abs((pts - centre) @ normal)
        idx = np.sort(np.argpartition(resid, h - 1)[:h]) if h < len(pts) else np.arange(len(pts))
        if chosen is not None and np.array_equal(idx, chosen):
            break
        chosen = idx
        centre, normal, _ = fit(pts[idx])
    resid = np.abs((pts - centre) @ normal)
    band = max(inlier_m, 3.0 * 1.4826 * float(np.median(resid[chosen]) if chosen is not None else 0.0))
    inliers = pts[resid <= band]
    if len(inliers) < max(3, min_points):
        return np.full(3, np.nan)
    _, normal, evals = fit(inliers)
    if float(np.sqrt(max(float(evals[1]), 0.0))) < min_spread_m:
        return np.full(3, np.nan)
    return _up(normal)


def _surface_normal(cfg: FeatureConfig, surf_xyz: npt.NDArray[np.float64],
                    surf_normals: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    sc = cfg.surface
    if len(surf_xyz) < sc.min_points:
        return np.full(3, np.nan)
    if sc.normal == "robust":
        return robust_plane_normal(surf_xyz, min_points=sc.min_points, min_spread_m=sc.min_spread_m,
                                   inlier_m=sc.inlier_m)
    if sc.min_spread_m > 0:
        q = surf_xyz - surf_xyz.mean(axis=0)
        if float(np.sqrt(max(np.linalg.eigvalsh(q.T @ q / len(q))[1], 0.0))) < sc.min_spread_m:
            return np.full(3, np.nan)
    if sc.normal == "plane":
        return plane_normal(surf_xyz)
    return mean_normal(surf_normals)


def _surface(cfg: FeatureConfig, ground_xyz: npt.NDArray[np.float64], box: Box
             ) -> tuple[npt.NDArray[np.int64], float]:
    """Indices into ``ground_xyz`` of the surface around ``box``: the footprint scaled by
    ``surface.scale``, grown by 1.25 times a step up to ``surface.max_scale`` while it holds fewer
    than ``surface.min_points`` points (see :class:`~workbench.features.config.SurfaceConfig`)."""
    sc = cfg.surface
    scale = sc.scale
    while True:
        idx = np.flatnonzero(surface_points(ground_xyz, box, scale))
        if len(idx) >= sc.min_points or scale >= sc.max_scale:
            return idx, scale
        scale = min(scale * 1.25, sc.max_scale)


def compute_frame_features(xyz: npt.ArrayLike, config: FeatureConfig | None = None, *,
                           sensor_origin: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> FrameFeatures:
    """Perception features of one frame.

    ``xyz`` (N, 3) float32 or float64: points in the gravity-aligned robot frame (x forward, y left,
    z up, metres); non-finite points are ignored. ``sensor_origin``: the sensor's position in that
    frame (used when normals are oriented towards the sensor). Deterministic; the result does not
    depend on the order of the points beyond floating-point rounding.
    """
    cfg = config or FeatureConfig()
    pts = as_points(xyz)
    n_in = len(pts)
    c = cfg.crop
    keep = crop_points(pts, (c.x_min_m, c.x_max_m), (c.y_min_m, c.y_max_m), (c.z_min_m, c.z_max_m))
    kept_idx = np.flatnonzero(keep)
    used = pts[kept_idx]
    labels_out = np.full(n_in, LABEL_OUTSIDE, dtype=np.int32)

    if cfg.voxel_m > 0:
        grid = voxel_downsample(used, cfg.voxel_m)
        work, inverse, cell_m = grid.centroids, grid.inverse, cfg.voxel_m
    else:
        work, inverse, cell_m = used, np.arange(len(used)), cfg.normals.cell_m
    nc = cfg.normals
    normals = estimate_normals(work, k=nc.k, radius_m=nc.radius_m, method=nc.method, cell_m=cell_m,
                               orient=nc.orient, sensor_origin=sensor_origin)
    seg = segment_ground(normals, cfg.ground.cos_threshold)
    g_normal = seg.ground_normal
    work_labels = cluster_obstacles(work, seg.is_ground, eps_m=cfg.cluster.eps_m,
                                    min_points=cfg.cluster.min_points)
    labels = work_labels[inverse]
    if cfg.ground.refine:
        labels = refine_by_height(used, labels, height_m=cfg.ground.refine_height_m,
                                  ring_m=cfg.ground.ring_m, margin_m=cell_m, ground_normal=g_normal)
    # per cluster: members, box, robot filter
    candidates: list[tuple[float, float, float, npt.NDArray[np.int64], Box]] = []
    n_rejected = 0
    obst_idx = np.flatnonzero(labels >= 0)
    order = obst_idx[np.argsort(labels[obst_idx], kind="stable")]
    _, starts = np.unique(labels[order], return_index=True)
    ends = np.r_[starts[1:], len(order)] if len(starts) else starts
    for s, e in zip(starts, ends, strict=True):
        members = order[s:e]
        obj = used[members]
        box = bounding_box(obj)
        if not cfg.robot.admits(box.size_m):
            labels[members] = LABEL_REJECTED
            n_rejected += 1
            continue
        mean = obj.mean(axis=0)
        candidates.append((float(math.hypot(mean[0], mean[1])), float(mean[0]), float(mean[1]), members, box))
    candidates.sort(key=lambda t: t[:3])

    # surface candidates: ground by the final labels and by the normal test
    ground_idx = np.flatnonzero((labels == GROUND) & seg.is_ground[inverse])
    ground_xyz = used[ground_idx]
    means = np.array([used[m].mean(axis=0) for *_, m, _ in candidates]).reshape(-1, 3)
    target = select_target(means, corridor_width_m=cfg.target.corridor_width_m,
                           max_range_m=cfg.target.max_range_m)
    obstacles = []
    final = np.where(labels >= 0, LABEL_GROUND, labels).astype(np.int32)
    for oid, (*_, members, box) in enumerate(candidates):
        final[members] = oid
        obj = used[members]
        mean = means[oid]
        ell = fit_ellipsoid(_member_centroids(obj, inverse[members]))
        local, _ = _surface(cfg, ground_xyz, box)
        surf_idx = ground_idx[local]
        n_surface = len(surf_idx)
        normal = _surface_normal(cfg, used[surf_idx], normals[inverse[surf_idx]])
        if n_surface == 0 or not np.isfinite(normal).all():
            normal, n_surface = g_normal, 0
        angles = surface_normal_angles(normal, mean, reference=cfg.surface.theta_reference)
        shape = ell.score if cfg.vpp.shape_feature == "shape_score" else ell.rms
        g_raw, g = vpp_score(box.volume_m3 * cfg.vpp.volume_scale, shape * cfg.vpp.shape_scale,
                             angles.theta_rad, cfg.delta)
        dx, dy, dz = box.size_m
        obstacles.append(ObstacleFeatures(
            obstacle=oid, is_target=oid == target, cx=float(mean[0]), cy=float(mean[1]),
            cz=float(mean[2]), dx=dx, dy=dy, dz=dz, volume_m3=box.volume_m3, shape_rms=ell.rms,
            shape_score=ell.score, n_points=len(members), n_surface=n_surface, nx=angles.normal[0],
            ny=angles.normal[1], nz=angles.normal[2], theta_rad=angles.theta_rad,
            slope_rad=angles.slope_rad, g=g, g_raw=g_raw,
            vpp_class=vpp_class(g, cfg.vpp.t_low, cfg.vpp.t_high)))
    labels_out[kept_idx] = final
    return FrameFeatures(obstacles=tuple(obstacles), ground_normal=(float(g_normal[0]), float(g_normal[1]),
                                                                    float(g_normal[2])),
                         n_points_in=n_in, n_points_used=len(used), n_voxels=len(work),
                         n_rejected=n_rejected, target=target, labels=labels_out)
