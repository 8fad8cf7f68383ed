"""Surface normals: the eigenvector of the smallest eigenvalue of each point's neighbourhood covariance.

Two neighbourhood searches give the same kind of estimate:

``"knn"``
    The study's definition: the ``k`` nearest points within ``radius_m`` (scipy ``cKDTree``). Exact
    but slow: the tree query dominates.
``"grid"``
    The points in the ``(2w + 1)**3`` block of cubic cells of side ``cell_m`` around a point's cell
    (a compiled loop over the occupied cells in key order: for each of the 2w + 1 x offsets the
    block's cells are one run of the sorted cells, so the cost follows the occupied cells, not the
    grid's extent). On a voxel-downsampled cloud with ``cell_m`` equal to the voxel size each cell
    holds one point, so the block plays the role of the k-neighbourhood;
    ``w`` is chosen so a planar block holds about ``k`` points and the block stays inside
    ``radius_m``: ``w = min(round((sqrt(k) - 1) / 2), floor(radius_m / cell_m - 1 / 2))``, at least 1
    (k = 30, r = 0.2 m, 3 cm cells: w = 2, a 15 cm block, as the k = 30 neighbourhood of 3 cm voxels
    on a surface reaches about 9 cm). Some 20 times faster than ``"knn"`` on the same voxel cloud
    (whose tree query is not compiled), with 99.7 % of the ground labels equal.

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
    from workbench.features import _compiled

    a = np.ascontiguousarray(cov, dtype=np.float64)
    if a.ndim != 3 or a.shape[1:] != (3, 3):
        raise FeatureError(f"cov must be an (M, 3, 3) array of matrices; got shape {a.shape}")
    return _compiled.smallest_eigvecs(a)


def _grid_normals(pts: npt.NDArray[np.float64], cell_m: float, w: int) -> npt.NDArray[np.float64]:
    from workbench.features import _compiled

    centre = pts.mean(axis=0)  # small coordinates keep the moment sums well conditioned
    try:
        return _compiled.grid_normals(np.ascontiguousarray(pts), centre, 1.0 / cell_m, w,
                                      _compiled.dense_cells(len(pts)))
    except ValueError as err:
        raise FeatureError("estimate_normals needs finite points; crop or mask NaN/inf points first") from err
    except OverflowError as err:
        raise FeatureError(f"estimate_normals: the points span too many cells of {cell_m!r} m") from err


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
