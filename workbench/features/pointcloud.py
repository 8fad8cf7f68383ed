"""Point-cloud basics: rigid transforms, range crops and voxel downsampling.

All coordinates are metres. Kernels take ``(N, 3)`` arrays and never modify their input.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from workbench.core.errors import FeatureError

__all__ = ["VoxelGrid", "as_points", "crop_points", "rigid_transform", "voxel_downsample"]

FloatArray = npt.NDArray[np.floating]

# A dense occupancy table is faster than sorting below this many cells (8 bytes each).
_DENSE_CELLS_MAX = 16_000_000


def as_points(xyz: npt.ArrayLike, name: str = "xyz") -> npt.NDArray[np.float64]:
    """``xyz`` as a float64 ``(N, 3)`` array, or :class:`FeatureError` naming the bad shape."""
    arr = np.asarray(xyz)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise FeatureError(f"{name} must be an (N, 3) array of points; got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.number):
        raise FeatureError(f"{name} must be numeric; got dtype {arr.dtype}")
    return arr.astype(np.float64, copy=False)


def rigid_transform(xyz: npt.ArrayLike, matrix: npt.ArrayLike) -> FloatArray:
    """Apply a 4 x 4 homogeneous rigid transform: ``p' = R p + t``.

    ``xyz`` (N, 3) in the source frame; ``matrix`` (4, 4) maps source to target coordinates
    (rotation in ``[:3, :3]``, translation in metres in ``[:3, 3]``). Computed in float64; the result
    keeps the input's float dtype (float32 in, float32 out). Raises :class:`FeatureError` when the
    matrix is not a rigid transform (rotation not orthonormal with det +1, last row not 0 0 0 1).
    """
    pts = as_points(xyz)
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape != (4, 4):
        raise FeatureError(f"transform matrix must be 4 x 4; got shape {m.shape}")
    rot, trans = m[:3, :3], m[:3, 3]
    if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        raise FeatureError(f"transform matrix last row must be [0, 0, 0, 1]; got {m[3].tolist()}")
    if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
        raise FeatureError("transform matrix rotation part is not a proper rotation (orthonormal, det +1)")
    out = pts @ rot.T + trans
    in_dtype = np.asarray(xyz).dtype
    return out.astype(in_dtype if np.issubdtype(in_dtype, np.floating) else np.float64, copy=False)


def crop_points(xyz: npt.ArrayLike, x_m: tuple[float, float], y_m: tuple[float, float],
                z_m: tuple[float, float]) -> npt.NDArray[np.bool_]:
    """Boolean mask (N,) of the finite points inside the closed box ``x_m x y_m x z_m`` (metres)."""
    pts = as_points(xyz)
    x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
    mask: npt.NDArray[np.bool_] = ((x >= x_m[0]) & (x <= x_m[1]) & (y >= y_m[0]) & (y <= y_m[1])
                                   & (z >= z_m[0]) & (z <= z_m[1]))
    return mask  # NaN compares false, so non-finite points are dropped too


@dataclass(frozen=True, eq=False)
class VoxelGrid:
    """Result of :func:`voxel_downsample`.

    ``centroids`` float64 (M, 3): mean of the points in each occupied voxel, in metres;
    ``counts`` int64 (M,): points per voxel; ``ijk`` int64 (M, 3): integer voxel coordinates
    (``floor(p / voxel_m)``); ``inverse`` int64 (N,): voxel of each input point. Voxels are ordered by
    ``ijk`` (lexicographically), so the result does not depend on the order of the input points.
    """

    voxel_m: float
    centroids: npt.NDArray[np.float64]
    counts: npt.NDArray[np.int64]
    ijk: npt.NDArray[np.int64]
    inverse: npt.NDArray[np.int64]

    @property
    def n_voxels(self) -> int:
        return int(self.counts.shape[0])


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
    if n_cells <= min(_DENSE_CELLS_MAX, 16 * n):  # a sparse table costs more than sorting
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
