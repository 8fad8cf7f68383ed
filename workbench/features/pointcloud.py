"""Point-cloud basics: rigid transforms, range crops and voxel downsampling.

All coordinates are metres. Kernels take ``(N, 3)`` arrays and never modify their input.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from workbench.core.errors import FeatureError

__all__ = ["VoxelGrid", "as_points", "crop_points", "rigid_parts", "rigid_transform", "viewing_copy",
           "voxel_downsample"]

FloatArray = npt.NDArray[np.floating]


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
    rot, trans = rigid_parts(matrix)
    out = pts @ rot.T + trans
    in_dtype = np.asarray(xyz).dtype
    return out.astype(in_dtype if np.issubdtype(in_dtype, np.floating) else np.float64, copy=False)


def rigid_parts(matrix: npt.ArrayLike) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Rotation (3, 3) and translation (3,) of a 4 x 4 rigid transform, checked as
    :func:`rigid_transform` checks it."""
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape != (4, 4):
        raise FeatureError(f"transform matrix must be 4 x 4; got shape {m.shape}")
    rot, trans = m[:3, :3], m[:3, 3]
    if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        raise FeatureError(f"transform matrix last row must be [0, 0, 0, 1]; got {m[3].tolist()}")
    if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
        raise FeatureError("transform matrix rotation part is not a proper rotation (orthonormal, det +1)")
    return np.ascontiguousarray(rot), np.ascontiguousarray(trans)


def crop_points(xyz: npt.ArrayLike, x_m: tuple[float, float], y_m: tuple[float, float],
                z_m: tuple[float, float]) -> npt.NDArray[np.bool_]:
    """Boolean mask (N,) of the finite points inside the closed box ``x_m x y_m x z_m`` (metres)."""
    from workbench.features import _compiled

    pts = np.ascontiguousarray(as_points(xyz))
    lo = np.array([x_m[0], y_m[0], z_m[0]], dtype=np.float64)
    hi = np.array([x_m[1], y_m[1], z_m[1]], dtype=np.float64)
    return _compiled.crop_mask(pts, lo, hi)  # NaN compares false, so non-finite points are dropped too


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
    with a hash table and a sort of the occupied voxels; both give the same result.
    """
    from workbench.features import _compiled

    pts = np.ascontiguousarray(as_points(xyz))
    if not voxel_m > 0:
        raise FeatureError(f"voxel_m must be > 0; got {voxel_m!r}")
    if pts.shape[0] == 0:
        empty = np.zeros((0, 3))
        return VoxelGrid(voxel_m, empty, np.zeros(0, np.int64), np.zeros((0, 3), np.int64),
                         np.zeros(0, np.int64))
    try:
        centroids, counts, ijk, inverse = _compiled.voxel_grid(pts, 1.0 / voxel_m,
                                                                  _compiled.dense_cells(len(pts)))
    except ValueError as err:
        raise FeatureError("voxel_downsample needs finite points; crop or mask NaN/inf points first") from err
    except OverflowError:  # more voxels in the bounding grid than int64 keys can number
        centroids, counts, ijk, inverse = _sparse_voxels(pts, voxel_m)
    return VoxelGrid(float(voxel_m), centroids, counts, ijk, inverse)


def _sparse_voxels(pts: npt.NDArray[np.float64], voxel_m: float) -> tuple[
        npt.NDArray[np.float64], npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """:func:`voxel_downsample` by sorting voxel coordinates (any extent): centroids, counts, ijk,
    inverse."""
    cells = np.floor(pts * (1.0 / voxel_m))
    if not bool((np.abs(cells) < 2.0**62).all()):
        raise FeatureError(f"voxel_downsample: points up to {float(np.abs(pts).max())!r} m are too far "
                           f"out for voxels of {voxel_m!r} m")
    ijk, inverse, counts = np.unique(cells.astype(np.int64), axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    m = len(ijk)
    sums = np.stack([np.bincount(inverse, weights=pts[:, a], minlength=m) for a in range(3)], axis=1)
    return sums / counts[:, None], counts.astype(np.int64), ijk, inverse.astype(np.int64)


def viewing_copy(xyz: npt.NDArray[np.float32], max_points: int, voxel_m: float) -> npt.NDArray[np.float32]:
    """The cheap copy of a cloud (N, 3) that the store keeps for viewing: thinned to at most
    ``max_points`` points by an even stride, then (``voxel_m > 0``) merged per voxel of that side
    (m). Returns a new float32 (M, 3) array; ``xyz`` must be finite."""
    sample = xyz
    if sample.shape[0] > max_points:
        sample = sample[:: -(-sample.shape[0] // max_points)]
    if voxel_m > 0:
        return voxel_downsample(sample, voxel_m).centroids.astype(np.float32)
    return np.array(sample, dtype=np.float32, copy=True)
