"""One frame of a run's viewing cloud, in the robot frame when a static transform says how, with each
point classed as target obstacle, other obstacle, ground or plain point for colouring."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt

from workbench.core import DecodeError
from workbench.decode import transform_to_matrix
from workbench.features import rigid_transform

__all__ = ["CLASS_GROUND", "CLASS_OBSTACLE", "CLASS_POINT", "CLASS_TARGET", "Box3", "classify_points",
           "quaternion_matrix", "to_parent"]

CLASS_POINT: Final = 0
"""A point of a frame without perception features (nothing to tell ground from rocks)."""
CLASS_GROUND: Final = 1
CLASS_OBSTACLE: Final = 2
CLASS_TARGET: Final = 3

_MARGIN_M: Final = 0.02


@dataclass(frozen=True, slots=True)
class Box3:
    """An obstacle's axis-aligned box: centre (m) and size (m), and whether it is the target."""

    cx: float
    cy: float
    cz: float
    dx: float
    dy: float
    dz: float
    is_target: bool


def quaternion_matrix(t: Sequence[float], q: Sequence[float]) -> npt.NDArray[np.float64]:
    """The 4x4 rigid transform of translation ``t`` (m) and quaternion ``q`` = (x, y, z, w)
    (:func:`workbench.decode.transform_to_matrix`); a zero or non-finite quaternion is read as no
    rotation, so a page still shows the points of a run with a broken static transform."""
    try:
        return transform_to_matrix([float(v) for v in t], [float(v) for v in q])
    except DecodeError:
        return transform_to_matrix([float(v) for v in t], [0.0, 0.0, 0.0, 1.0])


def classify_points(xyz: npt.ArrayLike, boxes: Sequence[Box3]) -> npt.NDArray[np.int8]:
    """Class (N,) of each point of ``xyz`` (N, 3): inside the target's box (2 cm margin), inside another
    obstacle's box, else ground; all :data:`CLASS_POINT` when there are no boxes."""
    pts = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    out = np.full(len(pts), CLASS_POINT if not boxes else CLASS_GROUND, dtype=np.int8)
    for box in sorted(boxes, key=lambda b: b.is_target):  # the target last: it wins overlaps
        half = np.array([box.dx, box.dy, box.dz]) / 2 + _MARGIN_M
        inside = (np.abs(pts - np.array([box.cx, box.cy, box.cz])) <= half).all(axis=1)
        out[inside] = CLASS_TARGET if box.is_target else CLASS_OBSTACLE
    return out


def to_parent(xyz: npt.ArrayLike, matrix: npt.ArrayLike | None) -> npt.NDArray[np.float64]:
    """``xyz`` (N, 3) mapped by ``matrix`` (4x4), or unchanged when there is none."""
    pts = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    return pts if matrix is None else np.asarray(rigid_transform(pts, matrix), dtype=np.float64)
