"""twin: what the campaign simulator and replays share of MuJoCo.

The scene (a ground, a rock, the arm, compiled from the MJCF template ``sim_replay/twin.xml``), the
rock models and the study's rock table, the push twin at run time, the predetermined push, and the
twin's parameters under one set of names: :class:`PhysicsConfig` and :class:`ArmConfig` are the
``[sim.physics]`` / ``[sim.arm]`` tables of the simulator and the ``[replay.physics]`` /
``[replay.arm]`` tables of a replay's parameter file.

- :class:`PushTwin` ``(ground, rock, physics, arm)``: a context manager; ``place_rock``, ``settle``,
  ``place_arm``, ``push``, ``cast_rays``;
- grounds :class:`HeightFieldGround` (a :class:`HeightMap`) and :class:`PlaneGround`;
  :func:`build_model` compiles them with a :class:`RockShape` (:func:`hull_rock`, :func:`box_rock`);
- :func:`plan_push_frame` and :func:`push_targets`: the predetermined push;
  :func:`coulomb_push_force_n`: what Coulomb friction says it takes.

Quaternions are ``(x, y, z, w)`` (the home of the conversions is :mod:`workbench.decode`);
:func:`mujoco_quat` / :func:`from_mujoco_quat` reorder at the MuJoCo boundary (inside, the rock's
pose becomes a matrix exactly as the simulator's bags were made:
:func:`workbench.twin.quaternion.mujoco_rotation`). The layer sits below ``sim`` and ``replay`` and
imports neither.
"""

from workbench.twin.config import STUDY_ROCKS, ArmConfig, PhysicsConfig, RockClass
from workbench.twin.heightmap import HeightMap
from workbench.twin.push import coulomb_push_force_n, plan_push_frame, push_axis, push_targets
from workbench.twin.pushtwin import PushFrame, PushTrace, PushTwin, SettleResult
from workbench.twin.quaternion import from_mujoco_quat, mujoco_quat
from workbench.twin.rock import RockShape, box_rock, hull_rock
from workbench.twin.scene import (
    RAY_GROUPS,
    Ground,
    HeightFieldGround,
    PlaneGround,
    build_model,
    template_path,
)

__all__ = [
    "RAY_GROUPS",
    "STUDY_ROCKS",
    "ArmConfig",
    "Ground",
    "HeightFieldGround",
    "HeightMap",
    "PhysicsConfig",
    "PlaneGround",
    "PushFrame",
    "PushTrace",
    "PushTwin",
    "RockClass",
    "RockShape",
    "SettleResult",
    "box_rock",
    "build_model",
    "coulomb_push_force_n",
    "from_mujoco_quat",
    "hull_rock",
    "mujoco_quat",
    "plan_push_frame",
    "push_axis",
    "push_targets",
    "template_path",
]
