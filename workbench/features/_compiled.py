"""Compiled loops (numba, ``cache=True``) behind this package's kernels.

Private: the public kernels in the domain modules validate their input, then call these on
contiguous float64 / int64 arrays (one specialisation per function, besides the frame's entry crop,
which also takes float32 and read-only clouds). The module is imported on first use, so importing
:mod:`workbench.features` does not import numba. Each loop follows the numpy formulation it
replaced operation for operation (the same closed forms and comparisons, point sums in point order),
so crops, voxels, labels and clusters are identical; where numpy summed differently (pairwise means,
BLAS dot products, the separable neighbourhood sums of the normals) results differ by rounding
only. The tests compare every loop with that numpy code (``tests/features/numpy_reference.py``). No
``parallel=True``: ingest runs one frame per worker process on shared cores.

Compiled code is cached on disk next to this file (``__pycache__``) or, when that is read-only, in
numba's user cache directory; ``NUMBA_CACHE_DIR`` overrides both (with none writable, the loops are
compiled in every process, with a warning). An empty cache takes 15 to 20 s to fill. :func:`warm_up`
loads (or compiles) every loop once per process: a forked worker inherits what its parent has
loaded.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba
import numpy as np
import numpy.typing as npt

__all__ = ["box_indices", "crop_mask", "crop_take", "crop_take_moved", "dbscan_labels", "dense_cells",
           "expand_labels", "grid_normals", "ground_candidates", "ground_labels", "group_by_label",
           "grow_cluster", "median_up", "ring_inliers", "ring_levels", "ring_normal_equations",
           "robust_plane", "scatter_labels", "smallest_eigvecs", "surface_indices", "unique_cells",
           "voxel_grid", "warm_up"]

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
B1 = npt.NDArray[np.bool_]

_F = TypeVar("_F", bound=Callable[..., Any])
_cache_warned: list[bool] = []


def _jit(fn: _F) -> _F:
    """``numba.njit(cache=True)``; without any writable cache directory (the package's and numba's
    user cache directory both read-only, and no ``NUMBA_CACHE_DIR``), ``njit`` without a cache."""
    try:
        return cast(_F, numba.njit(cache=True)(fn))
    except RuntimeError:  # numba: "no locator available": nowhere to cache
        if not _cache_warned:
            _cache_warned.append(True)
            warnings.warn("workbench.features: no writable numba cache directory, so its compiled kernels "
                          "are compiled again in every process (15 to 20 s); set NUMBA_CACHE_DIR to a "
                          "writable directory", RuntimeWarning, stacklevel=2)
        return cast(_F, numba.njit(fn))


_TWO_PI_3 = 2 * math.pi / 3
_PI_3 = math.pi / 3
_NO_KEY = -1
_HASH_MUL = np.uint64(0x9E3779B97F4A7C15)
_CELL_MAX = 2.0**60  # flat cell keys stay well inside int64
# A dense cell table (4 bytes a cell) beats hashing and sorting the occupied cells up to about 16 cells
# a point; never more than this many cells.
_DENSE_CELLS_MAX = 16_000_000


def dense_cells(n_points: int) -> int:
    """Largest cell grid indexed with a dense table for ``n_points`` points (the ``dense_max`` argument)."""
    return min(_DENSE_CELLS_MAX, 16 * n_points + 4096)


@_jit
def crop_mask(pts: F64, lo: F64, hi: F64) -> B1:
    """Mask (N,) of the points inside the closed box ``lo..hi`` (3,); NaN compares false."""
    n = pts.shape[0]
    out = np.empty(n, dtype=np.bool_)
    x0, x1, y0, y1, z0, z1 = lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]
    for i in range(n):
        x, y, z = pts[i, 0], pts[i, 1], pts[i, 2]
        out[i] = x >= x0 and x <= x1 and y >= y0 and y <= y1 and z >= z0 and z <= z1
    return out


@_jit
def crop_take(pts: F64, lo: F64, hi: F64) -> tuple[I64, F64]:
    """Indices (M,) and copies (M, 3) of the points :func:`crop_mask` keeps, in input order."""
    n = pts.shape[0]
    idx = np.empty(n, dtype=np.int64)
    kept = np.empty((n, 3))
    x0, x1, y0, y1, z0, z1 = lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]
    m = 0
    for i in range(n):
        x, y, z = pts[i, 0], pts[i, 1], pts[i, 2]
        if x >= x0 and x <= x1 and y >= y0 and y <= y1 and z >= z0 and z <= z1:
            idx[m] = i
            kept[m, 0], kept[m, 1], kept[m, 2] = x, y, z
            m += 1
    return idx[:m], kept[:m]


@_jit
def crop_take_moved(pts: npt.NDArray[np.float32] | F64, rot: F64, trans: F64, lo: F64,
                    hi: F64) -> tuple[I64, F64]:
    """:func:`crop_take` of the points moved by ``rot`` (3, 3) and ``trans`` (3,) (``R p + t`` in
    float64, the input float32 or float64)."""
    n = pts.shape[0]
    idx = np.empty(n, dtype=np.int64)
    moved = np.empty((n, 3))
    x0, x1, y0, y1, z0, z1 = lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]
    m = 0
    for i in range(n):
        px, py, pz = np.float64(pts[i, 0]), np.float64(pts[i, 1]), np.float64(pts[i, 2])
        x = rot[0, 0] * px + rot[0, 1] * py + rot[0, 2] * pz + trans[0]
        y = rot[1, 0] * px + rot[1, 1] * py + rot[1, 2] * pz + trans[1]
        z = rot[2, 0] * px + rot[2, 1] * py + rot[2, 2] * pz + trans[2]
        if x >= x0 and x <= x1 and y >= y0 and y <= y1 and z >= z0 and z <= z1:
            idx[m] = i
            moved[m, 0], moved[m, 1], moved[m, 2] = x, y, z
            m += 1
    return idx[:m], moved[:m]


@_jit
def box_indices(pts: F64, x0: float, x1: float, y0: float, y1: float) -> I64:
    """Indices (ascending) of the points of ``pts`` (N, 3) with ``x0 <= x <= x1`` and ``y0 <= y <= y1``."""
    n = pts.shape[0]
    out = np.empty(n, dtype=np.int64)
    m = 0
    for i in range(n):
        x, y = pts[i, 0], pts[i, 1]
        if x >= x0 and x <= x1 and y >= y0 and y <= y1:
            out[m] = i
            m += 1
    return out[:m]


@_jit
def grow_cluster(pts: F64, lab: I64, members: I64, window: I64, footprint: F64, ring_m: float,
                 margin_m: float, plane: F64, tilt: float, thr: float, c: int, ground: int, join: float,
                 join_ring: float, rounds: int) -> None:
    """The rounds of :func:`~workbench.features.clusters.refine_by_height` for cluster ``c``, in place
    on ``lab`` (N,): ``members`` its points, ``window`` the points within ``ring_m`` of its footprint
    ``(x0, x1, y0, y1)``, the local ground ``z = plane[0] + plane[1] x + plane[2] y`` with ``tilt`` the
    length of its normal (1, -b, -c), ``thr`` the height threshold, ``join`` and ``join_ring`` its
    multiples for ground points inside the footprint and in the ring."""
    x0, x1, y0, y1 = footprint[0], footprint[1], footprint[2], footprint[3]
    for _ in range(rounds):
        keep = np.empty(window.shape[0], dtype=np.int64)
        m = 0
        for u in range(window.shape[0]):
            i = window[u]
            x, y, wl = pts[i, 0], pts[i, 1], lab[i]
            height = (pts[i, 2] - (plane[0] + plane[1] * x + plane[2] * y)) / tilt
            if x >= x0 and x <= x1 and y >= y0 and y <= y1:
                kept = (wl == c and height > thr) or (wl == ground and height > join * thr)
            else:
                kept = wl == ground and height > join_ring * thr
            if kept:
                keep[m] = i
                m += 1
        for i in members:
            lab[i] = ground
        members = keep[:m]
        for i in members:
            lab[i] = c
        if m == 0:
            break
        g0, g1, g2, g3 = np.inf, -np.inf, np.inf, -np.inf
        for i in members:
            g0, g1 = min(g0, pts[i, 0]), max(g1, pts[i, 0])
            g2, g3 = min(g2, pts[i, 1]), max(g3, pts[i, 1])
        g0, g1, g2, g3 = g0 - margin_m, g1 + margin_m, g2 - margin_m, g3 + margin_m
        if g0 == x0 and g1 == x1 and g2 == y0 and g3 == y1:
            break
        x0, x1, y0, y1 = g0, g1, g2, g3
        window = box_indices(pts, x0 - ring_m, x1 + ring_m, y0 - ring_m, y1 + ring_m)


@_jit
def ring_levels(x: F64, y: F64, z: F64, up: F64) -> tuple[F64, F64, F64, B1, float, float, float]:
    """The start of :func:`~workbench.features.clusters._ring_plane`: coordinates relative to their
    means (u, v, w), the first inliers (level along ``up`` within ``max(3 * 1.4826 * MAD, 0.01)`` of
    the median level) and the means."""
    n = x.shape[0]
    mx, my, mz = float(np.mean(x)), float(np.mean(y)), float(np.mean(z))
    u, v, w, level = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for i in range(n):
        u[i], v[i], w[i] = x[i] - mx, y[i] - my, z[i] - mz
        level[i] = u[i] * up[0] + v[i] * up[1] + w[i] * up[2]
    med = float(np.median(level))
    dev = np.empty(n)
    for i in range(n):
        dev[i] = abs(level[i] - med)
    band = max(3 * 1.4826 * float(np.median(dev)), 0.01)
    keep = np.empty(n, dtype=np.bool_)
    for i in range(n):
        keep[i] = dev[i] <= band
    return u, v, w, keep, mx, my, mz


@_jit
def ring_normal_equations(u: F64, v: F64, w: F64, keep: B1) -> tuple[F64, F64]:
    """Normal equations (3, 3) and right-hand side (3,) of ``w = a + b u + c v`` on the kept points."""
    n = 0
    su = sv = sw = suu = suv = svv = suw = svw = 0.0
    for i in range(u.shape[0]):
        if keep[i]:
            n += 1
            su += u[i]
            sv += v[i]
            sw += w[i]
            suu += u[i] * u[i]
            suv += u[i] * v[i]
            svv += v[i] * v[i]
            suw += u[i] * w[i]
            svw += v[i] * w[i]
    eq = np.array([[float(n), su, sv], [su, suu, suv], [sv, suv, svv]])
    return eq, np.array([sw, suw, svw])


@_jit
def ring_inliers(u: F64, v: F64, w: F64, keep: B1, coef: F64) -> tuple[float, B1, int, bool]:
    """Robust sigma (1.4826 * median |residual| of the kept points) of ``w - (a + b u + c v)``, the
    new inliers (within ``max(3 sigma, 0.01)``), their number and whether they are the kept ones."""
    n = u.shape[0]
    res = np.empty(n)
    m = 0
    for i in range(n):
        res[i] = abs(w[i] - (coef[0] + coef[1] * u[i] + coef[2] * v[i]))
        if keep[i]:
            m += 1
    kept = np.empty(m)
    m = 0
    for i in range(n):
        if keep[i]:
            kept[m] = res[i]
            m += 1
    sigma = 1.4826 * np.median(kept)
    band = max(3 * sigma, 0.01)
    new_keep = np.empty(n, dtype=np.bool_)
    count = 0
    same = True
    for i in range(n):
        new_keep[i] = res[i] <= band
        count += new_keep[i]
        same = same and new_keep[i] == keep[i]
    return sigma, new_keep, count, same


@_jit
def surface_indices(pts: F64, candidate: B1, lo: F64, hi: F64) -> I64:
    """Indices (ascending) of the candidate points inside the x-y footprint ``lo..hi`` and not below
    ``lo[2]`` (the comparisons of :func:`~workbench.features.surface.surface_points`)."""
    n = pts.shape[0]
    out = np.empty(n, dtype=np.int64)
    m = 0
    x0, x1, y0, y1, z0 = lo[0], hi[0], lo[1], hi[1], lo[2]
    for i in range(n):
        if candidate[i]:
            x, y, z = pts[i, 0], pts[i, 1], pts[i, 2]
            if x >= x0 and x <= x1 and y >= y0 and y <= y1 and z >= z0:
                out[m] = i
                m += 1
    return out[:m]


@_jit
def expand_labels(work_labels: I64, inverse: I64) -> I64:
    """``work_labels[inverse]``."""
    n = inverse.shape[0]
    out = np.empty(n, dtype=np.int64)
    for i in range(n):
        out[i] = work_labels[inverse[i]]
    return out


@_jit
def group_by_label(labels: I64) -> tuple[I64, I64]:
    """The indices of the points with label >= 0 grouped by label (ascending), ascending within a
    group (a stable argsort of their labels), and the group bounds (K + 1,) for labels 0..K-1."""
    n = labels.shape[0]
    k = 0
    for i in range(n):
        k = max(k, labels[i] + 1)
    bounds = np.zeros(k + 1, dtype=np.int64)
    for i in range(n):
        if labels[i] >= 0:
            bounds[labels[i] + 1] += 1
    for c in range(k):
        bounds[c + 1] += bounds[c]
    fill = bounds[:-1].copy()
    order = np.empty(bounds[k], dtype=np.int64)
    for i in range(n):
        c = labels[i]
        if c >= 0:
            order[fill[c]] = i
            fill[c] += 1
    return order, bounds


@_jit
def ground_candidates(labels: I64, work_ground: B1, inverse: I64, ground_label: int) -> B1:
    """``(labels == ground_label) & work_ground[inverse]``."""
    n = labels.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for i in range(n):
        out[i] = labels[i] == ground_label and work_ground[inverse[i]]
    return out


@_jit
def scatter_labels(n_in: int, outside: int, kept_idx: I64, labels: I64,
                   final_of: I64) -> npt.NDArray[np.int32]:
    """Labels (n_in,) int32: ``outside`` everywhere but at ``kept_idx``, which get ``final_of[label]``
    for labels >= 0 and their label otherwise."""
    out = np.full(n_in, outside, dtype=np.int32)
    for r in range(kept_idx.shape[0]):
        c = labels[r]
        out[kept_idx[r]] = final_of[c] if c >= 0 else c
    return out


# ---------------------------------------------------------------------------------------------- cells


@_jit
def _cell_keys(pts: F64, inv_cell: float, pad: int) -> tuple[I64, I64, I64]:
    """Flat keys (N,) of the integer cells ``floor(p * inv_cell)`` of the points in the grid with
    lower corner ``lo`` (3,) and shape ``dims`` (3,) padded by ``pad`` cells on every side:
    (flat, lo, dims). Raises ValueError for a non-finite point, OverflowError when the keys would
    not fit int64."""
    n = pts.shape[0]
    # floor is monotone: the extreme cells are the floors of the extreme scaled coordinates
    x0 = y0 = z0 = np.inf
    x1 = y1 = z1 = -np.inf
    total = 0.0  # NaN or inf anywhere makes it non-finite
    for i in range(n):
        x, y, z = pts[i, 0] * inv_cell, pts[i, 1] * inv_cell, pts[i, 2] * inv_cell
        total += x + y + z
        x0, x1 = min(x0, x), max(x1, x)
        y0, y1 = min(y0, y), max(y1, y)
        z0, z1 = min(z0, z), max(z1, z)
    if not math.isfinite(total):
        for i in range(n):
            for a in range(3):
                if not math.isfinite(pts[i, a]):
                    raise ValueError("non-finite point")
    lof = np.floor(np.array([x0, y0, z0]))
    hif = np.floor(np.array([x1, y1, z1]))
    lo = np.empty(3, dtype=np.int64)
    hi = np.empty(3, dtype=np.int64)
    for a in range(3):
        if not (abs(lof[a]) < _CELL_MAX and abs(hif[a]) < _CELL_MAX):
            raise OverflowError("cell index out of range")
        lo[a] = np.int64(lof[a]) - pad
        hi[a] = np.int64(hif[a])
    dims = np.empty(3, dtype=np.int64)
    for a in range(3):
        dims[a] = hi[a] - lo[a] + pad + 1
    if float(dims[0]) * float(dims[1]) * float(dims[2]) > _CELL_MAX:
        raise OverflowError("grid extent out of range")
    flat = np.empty(n, dtype=np.int64)
    d1, d2 = dims[1], dims[2]
    l0, l1, l2 = lo[0], lo[1], lo[2]
    for i in range(n):
        c0 = np.int64(np.floor(pts[i, 0] * inv_cell)) - l0
        c1 = np.int64(np.floor(pts[i, 1] * inv_cell)) - l1
        c2 = np.int64(np.floor(pts[i, 2] * inv_cell)) - l2
        flat[i] = (c0 * d1 + c1) * d2 + c2
    return flat, lo, dims


@_jit
def unique_cells(flat: I64, n_cells: int, dense_max: int) -> tuple[I64, I64]:
    """Sorted unique keys (M,) of ``flat`` (N,) in ``[0, n_cells)`` and the index of each key (N,).

    A dense table when ``n_cells <= dense_max``, else a hash table and a sort of the M keys; the
    results are the same."""
    n = flat.shape[0]
    inverse = np.empty(n, dtype=np.int64)
    if n_cells <= dense_max:
        table = np.zeros(n_cells, dtype=np.int32)  # dense_max < 2**31
        for i in range(n):
            table[flat[i]] = 1
        m = 0
        for c in range(n_cells):
            if table[c]:
                table[c] = m
                m += 1
        cells = np.empty(m, dtype=np.int64)
        for i in range(n):
            r = table[flat[i]]
            inverse[i] = r
            cells[r] = flat[i]
        return cells, inverse
    bits = 4
    while (1 << bits) < 2 * n:
        bits += 1
    cap = 1 << bits
    mask = cap - 1
    shift = np.uint64(64 - bits)
    keys = np.full(cap, _NO_KEY, dtype=np.int64)
    slot_id = np.empty(cap, dtype=np.int64)
    seen = np.empty(n, dtype=np.int64)  # keys in order of first appearance
    m = 0
    last_key, last_id = _NO_KEY, 0
    for i in range(n):
        key = flat[i]
        if key != last_key:
            s = np.int64((np.uint64(key) * _HASH_MUL) >> shift)
            while keys[s] != key and keys[s] != _NO_KEY:
                s = (s + 1) & mask
            if keys[s] == _NO_KEY:
                keys[s] = key
                slot_id[s] = m
                seen[m] = key
                m += 1
            last_key, last_id = key, slot_id[s]
        inverse[i] = last_id
    order = np.argsort(seen[:m])
    rank = np.empty(m, dtype=np.int64)
    cells = np.empty(m, dtype=np.int64)
    for r in range(m):
        rank[order[r]] = r
        cells[r] = seen[order[r]]
    for i in range(n):
        inverse[i] = rank[inverse[i]]
    return cells, inverse


@_jit
def voxel_grid(pts: F64, inv_voxel: float, dense_max: int) -> tuple[F64, I64, I64, I64]:
    """Voxel filter of ``pts`` (N >= 1, 3): (centroids (M, 3), counts (M,), ijk (M, 3), inverse (N,)),
    voxels in key order, sums accumulated in point order (as ``np.bincount`` does)."""
    n = pts.shape[0]
    flat, lo, dims = _cell_keys(pts, inv_voxel, 0)
    cells, inverse = unique_cells(flat, dims[0] * dims[1] * dims[2], dense_max)
    m = cells.shape[0]
    sums = np.zeros((m, 3))
    counts = np.zeros(m, dtype=np.int64)
    for i in range(n):
        r = inverse[i]
        counts[r] += 1
        sums[r, 0] += pts[i, 0]
        sums[r, 1] += pts[i, 1]
        sums[r, 2] += pts[i, 2]
    centroids = np.empty((m, 3))
    ijk = np.empty((m, 3), dtype=np.int64)
    d12, d2 = dims[1] * dims[2], dims[2]
    for r in range(m):
        for a in range(3):
            centroids[r, a] = sums[r, a] / counts[r]
        key = cells[r]
        ijk[r, 0] = key // d12 + lo[0]
        ijk[r, 1] = (key // d2) % dims[1] + lo[1]
        ijk[r, 2] = key % d2 + lo[2]
    return centroids, counts, ijk, inverse


# -------------------------------------------------------------------------------------------- normals


@_jit
def _eigvecs_scaled(a: F64, scale: F64) -> F64:
    """Unit eigenvectors (M, 3) of the smallest eigenvalue of symmetric 3 x 3 matrices given by their
    upper triangles ``a`` (M, 6: a00, a01, a02, a11, a12, a22) divided by ``scale`` (M,), their
    largest absolute entry (NaN: a non-finite matrix); NaN rows where degenerate.

    The closed form of :func:`~workbench.features.normals.smallest_eigenvectors`, step by step over
    all matrices (each step a short loop without a chain through the others, which lets the
    processor overlap the matrices)."""
    m = a.shape[0]
    q = np.empty(m)
    p = np.empty(m)
    phi = np.empty(m)
    for r in range(m):
        a00, a01, a02, a11, a12, a22 = a[r, 0], a[r, 1], a[r, 2], a[r, 3], a[r, 4], a[r, 5]
        qr = (a00 + a11 + a22) / 3
        p1 = a01 * a01 + a02 * a02 + a12 * a12
        b00, b11, b22 = a00 - qr, a11 - qr, a22 - qr
        pr = math.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2 * p1) / 6)
        psafe = pr if pr > 0 else 1.0
        det_b = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02)
                 + a02 * (a01 * a12 - b11 * a02)) / psafe**3.0
        q[r], p[r], phi[r] = qr, pr, min(max(det_b / 2, -1.0), 1.0)
    for r in range(m):
        phi[r] = math.acos(phi[r]) / 3
    lam = np.empty(m)
    gap = np.empty(m)
    for r in range(m):
        lam[r] = q[r] + 2 * p[r] * math.cos(phi[r] + _TWO_PI_3)  # the smallest of the three
    for r in range(m):
        gap[r] = q[r] - 2 * p[r] * math.cos(phi[r] + _PI_3) - lam[r]  # the middle one minus it
    out = np.empty((m, 3))
    for r in range(m):
        a00, a01, a02, a11, a12, a22 = a[r, 0], a[r, 1], a[r, 2], a[r, 3], a[r, 4], a[r, 5]
        lr = lam[r]
        # rows of A - lam I: (r00, a01, a02), (a01, r11, a12), (a02, a12, r22); their cross products
        # 0 x 1, 0 x 2 and 1 x 2 as np.cross computes them
        r00, r11, r22 = a00 - lr, a11 - lr, a22 - lr
        c0x, c0y, c0z = a01 * a12 - a02 * r11, a02 * a01 - r00 * a12, r00 * r11 - a01 * a01
        c1x, c1y, c1z = a01 * r22 - a02 * a12, a02 * a02 - r00 * r22, r00 * a12 - a01 * a02
        c2x, c2y, c2z = r11 * r22 - a12 * a12, a12 * a02 - a01 * r22, a01 * a12 - r11 * a02
        n0 = c0x * c0x + c0y * c0y + c0z * c0z
        n1 = c1x * c1x + c1y * c1y + c1z * c1z
        n2 = c2x * c2x + c2y * c2y + c2z * c2z
        if n0 >= n1 and n0 >= n2:
            vx, vy, vz, nn = c0x, c0y, c0z, n0
        elif n1 >= n2:
            vx, vy, vz, nn = c1x, c1y, c1z, n1
        else:
            vx, vy, vz, nn = c2x, c2y, c2z, n2
        norm = math.sqrt(nn)
        # a unique smallest direction needs a clear gap below the middle eigenvalue
        if scale[r] > 0 and p[r] > 1e-12 and gap[r] > 1e-6 and norm > 1e-18:
            out[r, 0], out[r, 1], out[r, 2] = vx / norm, vy / norm, vz / norm
        else:
            out[r, 0] = out[r, 1] = out[r, 2] = math.nan
    return out


@_jit
def _scaled_upper(a: F64) -> F64:
    """Scale (M,) of each row of ``a`` (M, 6) by its largest absolute entry, dividing the row in place
    (a zero row stays zero; a non-finite row gets scale NaN)."""
    m = a.shape[0]
    scale = np.empty(m)
    for r in range(m):
        s = 0.0
        finite = True
        for c in range(6):
            v = a[r, c]
            if not math.isfinite(v):
                finite = False
            s = max(s, abs(v))
        if not finite:
            scale[r] = math.nan
            continue
        scale[r] = s
        d = s if s > 0 else 1.0
        for c in range(6):
            a[r, c] = a[r, c] / d
    return scale


@_jit
def smallest_eigvecs(cov: F64) -> F64:
    """:func:`_eigvecs_scaled` of ``cov`` (M, 3, 3) (its upper triangles; the scale is the largest
    absolute entry of the whole matrix)."""
    m = cov.shape[0]
    a = np.empty((m, 6))
    scale = np.empty(m)
    for r in range(m):
        s = 0.0
        finite = True
        for i in range(3):
            for j in range(3):
                v = cov[r, i, j]
                if not math.isfinite(v):
                    finite = False
                s = max(s, abs(v))
        scale[r] = s if finite else math.nan
        d = s if s > 0 and finite else 1.0
        a[r, 0], a[r, 1], a[r, 2] = cov[r, 0, 0] / d, cov[r, 0, 1] / d, cov[r, 0, 2] / d
        a[r, 3], a[r, 4], a[r, 5] = cov[r, 1, 1] / d, cov[r, 1, 2] / d, cov[r, 2, 2] / d
    return _eigvecs_scaled(a, scale)


@_jit
def _block_normals(acc: F64) -> F64:
    """Normals (M, 3) from summed moments (M, 10): n, sx, sy, sz, sxx, sxy, sxz, syy, syz, szz;
    NaN where fewer than 3 points were summed."""
    m = acc.shape[0]
    cov = np.empty((m, 6))
    for r in range(m):
        n = acc[r, 0]
        nsafe = n if n > 0 else 1.0
        mx, my, mz = acc[r, 1] / nsafe, acc[r, 2] / nsafe, acc[r, 3] / nsafe
        cov[r, 0] = acc[r, 4] / nsafe - mx * mx
        cov[r, 1] = acc[r, 5] / nsafe - mx * my
        cov[r, 2] = acc[r, 6] / nsafe - mx * mz
        cov[r, 3] = acc[r, 7] / nsafe - my * my
        cov[r, 4] = acc[r, 8] / nsafe - my * mz
        cov[r, 5] = acc[r, 9] / nsafe - mz * mz
    out = _eigvecs_scaled(cov, _scaled_upper(cov))
    for r in range(m):
        if acc[r, 0] < 3:
            out[r, 0] = out[r, 1] = out[r, 2] = math.nan
    return out


@_jit
def grid_normals(pts: F64, centre: F64, inv_cell: float, w: int, dense_max: int) -> F64:
    """Normals (N, 3) of ``pts`` (N >= 1, 3) from the moments of the points in the (2w + 1)^3 block of
    cells ``floor(p * inv_cell)`` around each point's cell, coordinates taken relative to ``centre``.

    Cells are visited in key order (x, then y, then z); for each x offset the block's cells form one
    run of the sorted cell array (2w + 1 consecutive columns), found in a table of the first cell of
    every column, or, when the grid has too many columns for a table (more than ``dense_max``), by a
    pointer that only moves forward. Either way the sum visits the occupied cells of the runs only,
    in the same order."""
    n = pts.shape[0]
    flat, _, dims = _cell_keys(pts, inv_cell, w)
    increasing = True
    for i in range(1, n):
        if flat[i] <= flat[i - 1]:
            increasing = False
            break
    if increasing:  # one point per cell in key order: a voxel grid's centroids with cell = voxel
        cells, inverse = flat, np.arange(n)
    else:
        cells, inverse = unique_cells(flat, dims[0] * dims[1] * dims[2], dense_max)
    m = cells.shape[0]
    mom = np.zeros((m, 10))
    cx, cy, cz = centre[0], centre[1], centre[2]
    for i in range(n):
        r = inverse[i]
        x, y, z = pts[i, 0] - cx, pts[i, 1] - cy, pts[i, 2] - cz
        mom[r, 0] += 1.0
        mom[r, 1] += x
        mom[r, 2] += y
        mom[r, 3] += z
        mom[r, 4] += x * x
        mom[r, 5] += x * y
        mom[r, 6] += x * z
        mom[r, 7] += y * y
        mom[r, 8] += y * z
        mom[r, 9] += z * z
    d1, d2 = dims[1], dims[2]
    kz = np.empty(m, dtype=np.int64)
    col = np.empty(m, dtype=np.int64)
    for r in range(m):
        col[r] = cells[r] // d2
        kz[r] = cells[r] - col[r] * d2
    acc = np.empty((m, 10))
    taps = 2 * w + 1
    n_cols = dims[0] * d1
    if n_cols <= dense_max:
        # first cell of every column (and of every later one): a run is two lookups
        col_start = np.empty(n_cols + 1, dtype=np.int64)
        u = 0
        for cc in range(n_cols + 1):
            while u < m and col[u] < cc:
                u += 1
            col_start[cc] = u
        for r in range(m):
            c, k = col[r], kz[r]
            s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = s8 = s9 = 0.0
            for t in range(taps):
                first = c + (t - w) * d1 - w  # column (i + a, j - w); the run ends after (i + a, j + w)
                for u in range(col_start[first], col_start[first + 2 * w + 1]):
                    if abs(kz[u] - k) <= w:
                        s0 += mom[u, 0]
                        s1 += mom[u, 1]
                        s2 += mom[u, 2]
                        s3 += mom[u, 3]
                        s4 += mom[u, 4]
                        s5 += mom[u, 5]
                        s6 += mom[u, 6]
                        s7 += mom[u, 7]
                        s8 += mom[u, 8]
                        s9 += mom[u, 9]
            acc[r, 0], acc[r, 1], acc[r, 2], acc[r, 3], acc[r, 4] = s0, s1, s2, s3, s4
            acc[r, 5], acc[r, 6], acc[r, 7], acc[r, 8], acc[r, 9] = s5, s6, s7, s8, s9
    else:
        # too many columns for a table: per x offset a pointer to the run that only moves forward
        start = np.zeros(taps, dtype=np.int64)
        stop = np.zeros(taps, dtype=np.int64)
        for r in range(m):
            c, k = col[r], kz[r]
            s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = s8 = s9 = 0.0
            for t in range(taps):
                first = c + (t - w) * d1 - w
                s = start[t]
                while s < m and col[s] < first:
                    s += 1
                start[t] = s
                e = max(stop[t], s)
                while e < m and col[e] <= first + 2 * w:
                    e += 1
                stop[t] = e
                for u in range(s, e):
                    if abs(kz[u] - k) <= w:
                        s0 += mom[u, 0]
                        s1 += mom[u, 1]
                        s2 += mom[u, 2]
                        s3 += mom[u, 3]
                        s4 += mom[u, 4]
                        s5 += mom[u, 5]
                        s6 += mom[u, 6]
                        s7 += mom[u, 7]
                        s8 += mom[u, 8]
                        s9 += mom[u, 9]
            acc[r, 0], acc[r, 1], acc[r, 2], acc[r, 3], acc[r, 4] = s0, s1, s2, s3, s4
            acc[r, 5], acc[r, 6], acc[r, 7], acc[r, 8], acc[r, 9] = s5, s6, s7, s8, s9
    cell_normals = _block_normals(acc)
    out = np.empty((n, 3))
    for i in range(n):
        r = inverse[i]
        out[i, 0], out[i, 1], out[i, 2] = cell_normals[r, 0], cell_normals[r, 1], cell_normals[r, 2]
    return out


@_jit
def median_up(normals: F64) -> F64:
    """Component-wise median (3,) of the finite rows of ``normals`` (N, 3) flipped to point up
    (z >= 0); NaN when no row is finite."""
    n = normals.shape[0]
    cols = np.empty((3, n))
    m = 0
    for i in range(n):
        x, y, z = normals[i, 0], normals[i, 1], normals[i, 2]
        if math.isfinite(x) and math.isfinite(y) and math.isfinite(z):
            if z < 0:
                x, y, z = -x, -y, -z
            cols[0, m], cols[1, m], cols[2, m] = x, y, z
            m += 1
    out = np.full(3, math.nan)
    if m > 0:
        for a in range(3):
            out[a] = np.median(cols[a, :m])
    return out


@_jit
def ground_labels(normals: F64, g: F64, cos_threshold: float) -> B1:
    """``|normal . g| >= cos_threshold`` per row of ``normals`` (N, 3); NaN rows are False."""
    n = normals.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for i in range(n):
        out[i] = abs(normals[i, 0] * g[0] + normals[i, 1] * g[1] + normals[i, 2] * g[2]) >= cos_threshold
    return out


# ------------------------------------------------------------------------------------- surface plane


@_jit
def _plane_fit(pts: F64, idx: I64) -> tuple[F64, F64, float, bool]:
    """Centre (3,), unit normal (3,) and middle eigenvalue of the covariance of ``pts[idx]`` (the
    closed form); ``ok`` is False where the closed form has no unique normal."""
    n = idx.shape[0]
    centre = np.zeros(3)
    for i in idx:
        for a in range(3):
            centre[a] += pts[i, a]
    for a in range(3):
        centre[a] /= n
    cov = np.zeros((1, 6))
    for i in idx:
        x, y, z = pts[i, 0] - centre[0], pts[i, 1] - centre[1], pts[i, 2] - centre[2]
        cov[0, 0] += x * x
        cov[0, 1] += x * y
        cov[0, 2] += x * z
        cov[0, 3] += y * y
        cov[0, 4] += y * z
        cov[0, 5] += z * z
    for c in range(6):
        cov[0, c] /= n
    scale = _scaled_upper(cov)
    normal = _eigvecs_scaled(cov, scale)[0]
    a00, a01, a02, a11, a12, a22 = cov[0, 0], cov[0, 1], cov[0, 2], cov[0, 3], cov[0, 4], cov[0, 5]
    q = (a00 + a11 + a22) / 3
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p = math.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2 * (a01 * a01 + a02 * a02 + a12 * a12)) / 6)
    psafe = p if p > 0 else 1.0
    det_b = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02)
             + a02 * (a01 * a12 - b11 * a02)) / psafe**3.0
    phi = math.acos(min(max(det_b / 2, -1.0), 1.0)) / 3
    mid = (q - 2 * p * math.cos(phi + _PI_3)) * scale[0]
    return centre, normal, mid, bool(np.isfinite(normal[0]))


@_jit
def _kth_smallest(values: F64, k: int) -> float:
    """The ``k``-th smallest (0-based) of ``values`` (finite, not modified): quickselect on a copy."""
    a = values.copy()
    lo, hi = 0, a.shape[0] - 1
    while lo < hi:
        pivot = a[(lo + hi) // 2]
        i, j = lo, hi
        while i <= j:
            while a[i] < pivot:
                i += 1
            while a[j] > pivot:
                j -= 1
            if i <= j:
                a[i], a[j] = a[j], a[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            break
    return float(a[k])


@_jit
def _plane_residuals(pts: F64, centre: F64, normal: F64) -> F64:
    n = pts.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = abs((pts[i, 0] - centre[0]) * normal[0] + (pts[i, 1] - centre[1]) * normal[1]
                     + (pts[i, 2] - centre[2]) * normal[2])
    return out


@_jit
def robust_plane(pts: F64, h: int, steps: int, inlier_m: float, min_points: int) -> tuple[F64, float, int]:
    """The fit of :func:`~workbench.features.surface.robust_plane_normal` on ``pts`` (N >= 3, 3): least
    trimmed squares keeping the ``h`` points closest to the plane for up to ``steps`` concentration
    steps, then the plane through the points within ``max(inlier_m, 3 * 1.4826 * MAD)`` of it.

    Returns (unit normal (3,), middle eigenvalue of the inliers' covariance, status): status 0 is a
    fit, 1 too few inliers (fewer than ``max(3, min_points)``), 2 a covariance without a unique
    smallest direction on the way (the caller then uses the numpy eigen solver's answer)."""
    n = pts.shape[0]
    centre, normal, mid, ok = _plane_fit(pts, np.arange(n))
    if not ok:
        return normal, mid, 2
    chosen = np.empty(0, dtype=np.int64)
    have = False
    for _ in range(steps):
        resid = _plane_residuals(pts, centre, normal)
        if h < n:  # the h smallest residuals (ties at the h-th by index), in ascending index order
            kth = _kth_smallest(resid, h - 1)
            ties = h - np.sum(resid < kth)
            idx = np.empty(h, dtype=np.int64)
            m = 0
            for i in range(n):
                r = resid[i]
                if r < kth or (r == kth and ties > 0):
                    if r == kth:
                        ties -= 1
                    idx[m] = i
                    m += 1
        else:
            idx = np.arange(n)
        if have and idx.shape[0] == chosen.shape[0] and np.all(idx == chosen):
            break
        chosen, have = idx, True
        centre, normal, mid, ok = _plane_fit(pts, idx)
        if not ok:
            return normal, mid, 2
    resid = _plane_residuals(pts, centre, normal)
    band = inlier_m
    if have:
        band = max(inlier_m, 3.0 * 1.4826 * np.median(resid[chosen]))
    inliers = np.flatnonzero(resid <= band)
    if inliers.shape[0] < max(3, min_points):
        return normal, mid, 1
    centre, normal, mid, ok = _plane_fit(pts, inliers)
    return normal, mid, 0 if ok else 2


# --------------------------------------------------------------------------------------------- DBSCAN


@_jit
def _find(parent: I64, i: int) -> int:
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@_jit
def dbscan_labels(pts: F64, eps: float, min_points: int, dense_max: int) -> I64:
    """DBSCAN labels (N,) of ``pts`` (N >= 1, 3), numbered as scikit-learn numbers them.

    Neighbours are the points within ``eps`` (inclusive, the point itself counted), found in cubic
    cells of side ``eps`` (the 27 cells around a point's cell). A point is core with at least
    ``min_points`` neighbours; clusters are the connected components of core points under the
    neighbour relation, numbered by their lowest point index (scikit-learn's expansion order); a
    non-core point with core neighbours joins the lowest-numbered of their clusters (the first
    expansion to reach it); the rest are noise (-1)."""
    n = pts.shape[0]
    eps2 = eps * eps
    # cells a hair wider than eps, so rounding never puts a neighbour two cells away
    flat, _, dims = _cell_keys(pts, 1.0 / (eps * (1 + 1e-9)), 1)
    cells, inverse = unique_cells(flat, dims[0] * dims[1] * dims[2], dense_max)
    m = cells.shape[0]
    # points grouped by cell (CSR), ascending point index within a cell
    start = np.zeros(m + 1, dtype=np.int64)
    for i in range(n):
        start[inverse[i] + 1] += 1
    for r in range(m):
        start[r + 1] += start[r]
    fill = start[:-1].copy()
    members = np.empty(n, dtype=np.int64)
    for i in range(n):
        r = inverse[i]
        members[fill[r]] = i
        fill[r] += 1
    d1, d2 = dims[1], dims[2]
    # the up to 27 occupied neighbour cells of each cell (-1 where empty), by binary search
    nbr = np.full((m, 27), -1, dtype=np.int64)
    for r in range(m):
        t = 0
        for a in range(-1, 2):
            for b in range(-1, 2):
                for c in range(-1, 2):
                    key = cells[r] + (a * d1 + b) * d2 + c
                    pos = np.searchsorted(cells, key)
                    if pos < m and cells[pos] == key:
                        nbr[r, t] = pos
                    t += 1
    core = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        r = inverse[i]
        x, y, z = pts[i, 0], pts[i, 1], pts[i, 2]
        count = 0
        for t in range(27):
            q = nbr[r, t]
            if q < 0:
                continue
            for u in range(start[q], start[q + 1]):
                j = members[u]
                dx, dy, dz = pts[j, 0] - x, pts[j, 1] - y, pts[j, 2] - z
                if dx * dx + dy * dy + dz * dz <= eps2:
                    count += 1
            if count >= min_points:
                break
        core[i] = count >= min_points
    parent = np.arange(n)
    for i in range(n):
        if not core[i]:
            continue
        r = inverse[i]
        x, y, z = pts[i, 0], pts[i, 1], pts[i, 2]
        for t in range(27):
            q = nbr[r, t]
            if q < 0:
                continue
            for u in range(start[q], start[q + 1]):
                j = members[u]
                if j <= i or not core[j]:
                    continue
                ri, rj = _find(parent, i), _find(parent, j)
                if ri == rj:
                    continue
                dx, dy, dz = pts[j, 0] - x, pts[j, 1] - y, pts[j, 2] - z
                if dx * dx + dy * dy + dz * dz <= eps2:
                    if ri < rj:
                        parent[rj] = ri
                    else:
                        parent[ri] = rj
    # roots are the lowest core index of each component: number them in index order
    cluster = np.full(n, -1, dtype=np.int64)
    k = 0
    for i in range(n):
        if core[i] and _find(parent, i) == i:
            cluster[i] = k
            k += 1
    labels = np.full(n, -1, dtype=np.int64)
    for i in range(n):
        if core[i]:
            labels[i] = cluster[_find(parent, i)]
    for i in range(n):
        if core[i]:
            continue
        r = inverse[i]
        x, y, z = pts[i, 0], pts[i, 1], pts[i, 2]
        best = -1
        for t in range(27):
            q = nbr[r, t]
            if q < 0:
                continue
            for u in range(start[q], start[q + 1]):
                j = members[u]
                if not core[j]:
                    continue
                dx, dy, dz = pts[j, 0] - x, pts[j, 1] - y, pts[j, 2] - z
                if dx * dx + dy * dy + dz * dz <= eps2 and (best < 0 or labels[j] < best):
                    best = labels[j]
        labels[i] = best
    return labels


def warm_up() -> None:
    """Load (or compile) every loop of this module for the argument types the kernels pass."""
    pts = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.01],
                    [0.01, 0.01, 0.02]])
    lo, hi = np.full(3, -1.0), np.full(3, 1.0)
    crop_mask(pts, lo, hi)
    frozen = pts.copy()
    frozen.setflags(write=False)  # a read-only cloud (a buffer's view) is another argument type
    frozen32 = pts.astype(np.float32)
    frozen32.setflags(write=False)
    for cloud in (pts, frozen):
        crop_take(cloud, lo, hi)
    for cloud32 in (pts.astype(np.float32), frozen32):
        crop_take_moved(cloud32, np.eye(3), np.zeros(3), lo, hi)
    for cloud in (pts, frozen):
        crop_take_moved(cloud, np.eye(3), np.zeros(3), lo, hi)
    box_indices(pts, -1.0, 1.0, -1.0, 1.0)
    lab = np.array([0, -1, 1, 0, -1])
    grow_cluster(pts, lab.copy(), np.array([0, 3]), np.arange(5), np.array([-1.0, 1.0, -1.0, 1.0]), 0.3, 0.03,
                 np.zeros(3), 1.0, 0.005, 0, -1, 2.0, 4.0, 4)
    surface_indices(pts, np.ones(len(pts), dtype=np.bool_), lo, hi)
    voxel_grid(pts, 100.0, 1 << 20)
    grid_normals(pts, np.zeros(3), 100.0, 1, 1 << 20)
    smallest_eigvecs(np.eye(3)[None].copy())
    ground_labels(pts, np.array([0.0, 0.0, 1.0]), 0.5)
    median_up(pts)
    inverse = np.array([0, 1, 2, 2, 1])
    expand_labels(lab, inverse)
    group_by_label(lab)
    ground_candidates(lab, np.ones(5, dtype=np.bool_), inverse, -1)
    scatter_labels(7, -2, np.arange(5), lab, np.array([0, 1]))
    dbscan_labels(pts, 0.5, 2, 1 << 20)
    robust_plane(pts, 4, 4, 0.02, 3)
    x, y, z = (np.ascontiguousarray(pts[:, a]) for a in range(3))
    u, v, w, keep, _, _, _ = ring_levels(x, y, z, np.array([0.0, 0.0, 1.0]))
    ring_normal_equations(u, v, w, keep)
    ring_inliers(u, v, w, keep, np.zeros(3))
