"""MuJoCo's quaternion order at the twin's boundary.

The workbench writes quaternions ``(x, y, z, w)`` (ROS's order; the conversions live in
:mod:`workbench.decode`: ``quaternion_to_matrix``, ``matrix_to_quaternion``). MuJoCo (``qpos``,
``mocap_quat``, MJCF ``quat`` attributes) and the simulator's truth sidecars (``*_quat_wxyz``) use
``(w, x, y, z)``. :func:`mujoco_quat` and :func:`from_mujoco_quat` only reorder the components, never
normalise: what crosses the boundary keeps its bits. :func:`mujoco_rotation` normalises MuJoCo's
quaternion in MuJoCo's order before handing it to the home (see there why).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from workbench.decode import quaternion_to_matrix

__all__ = ["from_mujoco_quat", "mujoco_quat", "mujoco_rotation"]

FloatArray = npt.NDArray[np.float64]


def mujoco_quat(q_xyzw: npt.ArrayLike) -> FloatArray:
    """MuJoCo's ``(w, x, y, z)`` of quaternions ``(x, y, z, w)``: shape (..., 4) -> (..., 4)."""
    return np.asarray(q_xyzw, dtype=np.float64)[..., [3, 0, 1, 2]]


def from_mujoco_quat(q_wxyz: npt.ArrayLike) -> FloatArray:
    """Quaternions ``(x, y, z, w)`` of MuJoCo's ``(w, x, y, z)``: shape (..., 4) -> (..., 4)."""
    return np.asarray(q_wxyz, dtype=np.float64)[..., [1, 2, 3, 0]]


def mujoco_rotation(q_wxyz: npt.ArrayLike) -> FloatArray:
    """Rotation matrix (3, 3) of one MuJoCo quaternion ``(w, x, y, z)``, normalised in that order and
    then turned into a matrix by the one home, :func:`workbench.decode.quaternion_to_matrix`.

    Why normalise here: the home divides by the norm of ``(x, y, z, w)`` along the last axis, the
    simulator always divided by ``np.linalg.norm`` of ``(w, x, y, z)``, and those norms differ in the
    last bit for about one body quaternion in seven. The rock's vertices
    (:meth:`PushTwin.rock_vertices_world`) place the push frame and so steer the physics: normalised
    by the home, 2 of the demo campaign's 90 bags (seed 0, runs 47 and 55) changed their bytes.
    """
    q = np.asarray(q_wxyz, dtype=np.float64)
    return quaternion_to_matrix(from_mujoco_quat(q / np.linalg.norm(q)), normalised=True)
