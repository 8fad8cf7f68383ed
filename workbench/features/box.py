"""Axis-aligned bounding boxes of obstacles in the robot frame."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from workbench.core.errors import FeatureError
from workbench.features.pointcloud import as_points

__all__ = ["Box", "bounding_box"]


@dataclass(frozen=True)
class Box:
    """Axis-aligned box: corners ``min_m``/``max_m`` (x, y, z metres)."""

    min_m: tuple[float, float, float]
    max_m: tuple[float, float, float]

    @property
    def center_m(self) -> tuple[float, float, float]:
        lo, hi = self.min_m, self.max_m
        return ((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2)

    @property
    def size_m(self) -> tuple[float, float, float]:
        lo, hi = self.min_m, self.max_m
        return (hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2])

    @property
    def volume_m3(self) -> float:
        dx, dy, dz = self.size_m
        return dx * dy * dz

    def scaled(self, factor: float) -> Box:
        """The box scaled by ``factor`` about its centre."""
        c, s = self.center_m, self.size_m
        lo = tuple(c[i] - factor * s[i] / 2 for i in range(3))
        hi = tuple(c[i] + factor * s[i] / 2 for i in range(3))
        return Box((lo[0], lo[1], lo[2]), (hi[0], hi[1], hi[2]))


def bounding_box(xyz: npt.ArrayLike) -> Box:
    """Axis-aligned bounding box of ``xyz`` (N >= 1, 3) in metres."""
    pts = as_points(xyz)
    if len(pts) == 0:
        raise FeatureError("bounding_box needs at least one point")
    cols = np.ascontiguousarray(pts.T)
    lo, hi = cols.min(axis=1), cols.max(axis=1)
    return Box((float(lo[0]), float(lo[1]), float(lo[2])), (float(hi[0]), float(hi[1]), float(hi[2])))
