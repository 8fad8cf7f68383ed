"""Ground segmentation by normal direction: the scene's median normal is the ground normal."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from workbench.core.errors import FeatureError

__all__ = ["GroundSegmentation", "ground_normal", "segment_ground"]

_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True, eq=False)
class GroundSegmentation:
    """``is_ground`` bool (N,); ``ground_normal`` float64 (3,), unit, pointing up (z >= 0)."""

    is_ground: npt.NDArray[np.bool_]
    ground_normal: npt.NDArray[np.float64]


def ground_normal(normals: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Median normal (3,) of ``normals`` (N, 3): the component-wise median of the normals flipped to
    point up, normalised. NaN rows are ignored; with no valid normal the answer is +z."""
    from workbench.features import _compiled

    n = np.ascontiguousarray(normals, dtype=np.float64)
    if n.ndim != 2 or n.shape[1] != 3:
        raise FeatureError(f"normals must be an (N, 3) array; got shape {n.shape}")
    med = _compiled.median_up(n)
    if not np.isfinite(med).all():
        return _UP.copy()
    norm = float(np.linalg.norm(med))
    return med / norm if norm > 0 else _UP.copy()


def segment_ground(normals: npt.ArrayLike, cos_threshold: float = 0.85,
                   normal: npt.ArrayLike | None = None) -> GroundSegmentation:
    """Label a point ground when ``|cos(normal, ground normal)| >= cos_threshold``.

    ``normals`` (N, 3) unit vectors (NaN rows are never ground); ``normal`` overrides the ground
    normal (3,), which is otherwise :func:`ground_normal` of ``normals``.
    """
    from workbench.features import _compiled

    n = np.ascontiguousarray(normals, dtype=np.float64)
    if n.ndim != 2 or n.shape[1] != 3:
        raise FeatureError(f"normals must be an (N, 3) array; got shape {n.shape}")
    g = ground_normal(n) if normal is None else np.asarray(normal, dtype=np.float64)
    if g.shape != (3,) or not np.isfinite(g).all() or np.linalg.norm(g) == 0:
        raise FeatureError(f"ground normal must be a finite non-zero 3-vector; got {g!r}")
    g = g / np.linalg.norm(g)
    if g[2] < 0:
        g = -g
    is_ground = _compiled.ground_labels(n, np.ascontiguousarray(g), float(cos_threshold))
    return GroundSegmentation(is_ground=is_ground, ground_normal=g)
