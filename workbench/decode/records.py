"""Typed records produced by the decoders (numpy arrays with units in their names)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

__all__ = ["PointCloud", "Pose", "TimeSource", "Transform", "Wrench"]

TimeSource = Literal["header", "log"]


@dataclass(frozen=True, slots=True)
class PointCloud:
    """A decoded ``sensor_msgs/PointCloud2``.

    ``xyz`` is float32 (n_valid, 3) in the cloud's own frame (``frame_id``): only finite points are
    kept. ``fields`` holds optional per-point arrays aligned with ``xyz`` (``intensity`` float32,
    ``rgb`` uint8 (n_valid, 3), and any other named field). ``n_points = width * height`` counts the
    points in the message, NaN/inf ones included. ``header_stamp_ns`` is 0 when the header stamp
    is zero.
    """

    header_stamp_ns: int
    frame_id: str
    width: int
    height: int
    xyz: npt.NDArray[np.float32]
    n_points: int
    fields: dict[str, npt.NDArray[np.generic]] = field(default_factory=dict)
    bounds_m: tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]] | None = None
    """Per-axis (min, max) of ``xyz`` when the decoder computed them on the way (else ``None``)."""

    @property
    def n_valid(self) -> int:
        return int(self.xyz.shape[0])


@dataclass(frozen=True, slots=True)
class Wrench:
    """A decoded ``geometry_msgs/WrenchStamped``: force in N, torque in N m, in ``frame_id``."""

    header_stamp_ns: int
    frame_id: str
    force_n: tuple[float, float, float]
    torque_nm: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Transform:
    """One ``geometry_msgs/TransformStamped`` from ``/tf`` or ``/tf_static``.

    Maps points in ``child_frame`` into ``parent_frame``: p_parent = R(rotation_xyzw) p_child +
    translation_m.
    """

    stamp_ns: int
    parent_frame: str
    child_frame: str
    translation_m: tuple[float, float, float]
    rotation_xyzw: tuple[float, float, float, float]
    static: bool


@dataclass(frozen=True, slots=True)
class Pose:
    """A decoded ``geometry_msgs/PoseStamped`` (e.g. the arm's end effector)."""

    header_stamp_ns: int
    frame_id: str
    position_m: tuple[float, float, float]
    orientation_xyzw: tuple[float, float, float, float]
