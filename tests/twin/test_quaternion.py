"""Quaternions: one convention (x, y, z, w), the conversions' home in decode, MuJoCo's order only at
the twin's boundary."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.core import DecodeError
from workbench.decode import matrix_to_quaternion, quaternion_to_matrix
from workbench.twin import from_mujoco_quat, mujoco_quat
from workbench.twin.quaternion import mujoco_rotation


def _random_rotations(n: int, seed: int = 0) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return quaternion_to_matrix(q)


@pytest.mark.parametrize(
    "rotation",
    [
        np.eye(3),
        np.diag([1.0, -1.0, -1.0]),  # half turns about x, y and z: each branch of the conversion
        np.diag([-1.0, 1.0, -1.0]),
        np.diag([-1.0, -1.0, 1.0]),
        *_random_rotations(20),
    ],
)
def test_a_matrix_turned_into_a_quaternion_and_back_is_the_same_rotation(rotation: np.ndarray) -> None:
    q = matrix_to_quaternion(rotation)
    assert np.linalg.norm(q) == pytest.approx(1.0)
    assert q[3] >= 0.0  # w, the last component, is never negative
    np.testing.assert_allclose(quaternion_to_matrix(q), rotation, atol=1e-12)


def test_the_quaternion_of_a_turn_about_z_is_x_y_z_w() -> None:
    angle = 0.7
    c, s = np.cos(angle), np.sin(angle)
    q = matrix_to_quaternion([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    assert q == pytest.approx([0.0, 0.0, np.sin(angle / 2), np.cos(angle / 2)])


def test_a_matrix_of_the_wrong_shape_is_a_decode_error() -> None:
    with pytest.raises(DecodeError, match=r"\(3, 3\)"):
        matrix_to_quaternion(np.eye(4))


def test_the_mujoco_boundary_only_reorders() -> None:
    q = np.random.default_rng(1).normal(size=(5, 4))
    wxyz = mujoco_quat(q)
    assert np.array_equal(wxyz[:, 0], q[:, 3])
    assert np.array_equal(wxyz[:, 1:], q[:, :3])
    assert np.array_equal(from_mujoco_quat(wxyz), q)


def test_the_twins_rotation_of_a_mujoco_quaternion_is_the_homes_rotation() -> None:
    for q in np.random.default_rng(2).normal(size=(200, 4)):
        np.testing.assert_allclose(mujoco_rotation(mujoco_quat(q)), quaternion_to_matrix(q), atol=1e-15)
