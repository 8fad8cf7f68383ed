"""Surface normals: the eigenvector of the smallest eigenvalue of each point's neighbourhood covariance.

Two neighbourhood searches give the same kind of estimate:

``"knn"``
    The study's definition: the ``k`` nearest points within ``radius_m`` (scipy ``cKDTree``). Exact
    but slow: the tree query dominates.
``"grid"``
    The points in the ``(2w + 1)**3`` block of cubic cells of side ``cell_m`` around a point's cell,
    summed separably through a dense cell table (3 (2w + 1) gathers per cell, not (2w + 1)^3).
    On a voxel-downsampled cloud with ``cell_m`` equal to the
    voxel size each cell holds one point, so the block plays the role of the k-neighbourhood;
    ``w`` is chosen so a planar block holds about ``k`` points and the block stays inside
    ``radius_m``: ``w = min(round((sqrt(k) - 1) / 2), floor(radius_m / cell_m - 1 / 2))``, at least 1
    (k = 30, r = 0.2 m, 3 cm cells: w = 2, a 15 cm block, as the k = 30 neighbourhood of 3 cm voxels
    on a surface reaches about 9 cm). About 4 times faster than ``"knn"`` on the same voxel cloud,
    with 99.7 % of the ground labels equal.

Both use a closed-form 3 x 3 eigen solution (no LAPACK call per point). Points with fewer than 3
neighbours, or whose neighbourhood is not flat enough to define a plane, get NaN normals.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
import numpy.typing as npt

from workbench.core.errors import FeatureError
from workbench.features.pointcloud import as_points

__all__ = ["NormalMethod", "NormalOrientation", "estimate_normals", "grid_half_width",
           "smallest_eigenvectors"]

NormalMethod = Literal["grid", "knn"]
NormalOrientation = Literal["up", "sensor"]

# Dense cell tables above this many cells fall back to a sorted lookup (int32 entries).
_DENSE_CELLS_MAX = 64_000_000


def grid_half_width(k: int, radius_m: float, cell_m: float) -> int:
    """Half width ``w`` (cells) of the grid neighbourhood that stands for "k nearest within radius"."""
    by_k = round((math.sqrt(k) - 1) / 2)
    by_radius = math.floor(radius_m / cell_m - 0.5)
    return max(1, min(by_k, by_radius))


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
    if n_cells <= _DENSE_CELLS_MAX:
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
