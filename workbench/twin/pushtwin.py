"""The push twin at run time: settle a rock, place the arm's push frame, run a push, cast rays.

:class:`PushTwin` is a context manager around one compiled model and its data. It is shared by the
campaign simulator and by replays of logged pushes (which drive the tool along a logged trajectory
through :meth:`PushTwin.push`). Quaternions in and out are ``(x, y, z, w)`` like everywhere in the
workbench; MuJoCo's ``(w, x, y, z)`` stays inside (:mod:`workbench.twin.quaternion`).

Friction is switched every step between ``mu_static`` and ``mu_kinetic`` with hysteresis on the
rock's speed (TWIN.md: that, with the compliant pusher, gives the breakaway peak; MuJoCo itself has
one coefficient).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from types import TracebackType
from typing import Any

import numpy as np
import numpy.typing as npt

from workbench.core import SimError, require
from workbench.decode import matrix_to_quaternion
from workbench.twin.config import ArmConfig, PhysicsConfig
from workbench.twin.quaternion import from_mujoco_quat, mujoco_quat, mujoco_rotation
from workbench.twin.rock import RockShape
from workbench.twin.scene import RAY_GROUPS, Ground, build_model

__all__ = ["PushFrame", "PushTrace", "PushTwin", "SettleResult"]

FloatArray = npt.NDArray[np.float64]

#: Window of the settle drift test (see PhysicsConfig.settle_drift_m).
_DRIFT_WINDOW_S = 0.5


@dataclass(frozen=True)
class SettleResult:
    """Outcome of :meth:`PushTwin.settle`: whether the rock came to rest, after how long, and where
    (body position (3,) and quaternion (x, y, z, w) in the world frame)."""

    settled: bool
    time_s: float
    position_m: FloatArray
    quat_xyzw: FloatArray


@dataclass(frozen=True)
class PushFrame:
    """The arm's push frame in the world: ``origin_m`` is the tool centre at the start, the columns of
    ``rotation`` are the push axis (x, along the ground), the lateral axis (y) and the ground normal
    (z)."""

    origin_m: FloatArray
    rotation: FloatArray

    @property
    def push_axis(self) -> FloatArray:
        return np.asarray(self.rotation[:, 0], dtype=np.float64)


@dataclass(frozen=True)
class PushTrace:
    """What a push produced, sampled every ``record_every`` steps (k samples).

    ``time_s`` (k,) from the start of the push; ``force_n`` / ``torque_nm`` (k, 3): the F/T sensor
    on the tool in the push frame (force the arm exerts on the tool: + x while pushing; includes the
    tool's weight, so tare it); ``tool_m`` (k, 3) tool centre in the world; ``rock_m`` (k, 3) and
    ``rock_quat_xyzw`` (k, 4) the rock's pose; ``actuator_force_n`` (k,) the push actuator's force;
    ``sliding`` (k,) the friction state.
    """

    time_s: FloatArray
    force_n: FloatArray
    torque_nm: FloatArray
    tool_m: FloatArray
    rock_m: FloatArray
    rock_quat_xyzw: FloatArray
    actuator_force_n: FloatArray
    sliding: npt.NDArray[np.bool_]


class PushTwin:
    """One ground, one rock, the arm: a compiled MuJoCo model and its state.

    Use as a context manager::

        with PushTwin(ground, rock, physics, arm) as twin:
            twin.place_rock(position, quat)
            result = twin.settle()
            twin.place_arm(frame)
            trace = twin.push(targets)
    """

    def __init__(self, ground: Ground, rock: RockShape, physics: PhysicsConfig, arm: ArmConfig) -> None:
        self._mj = require("mujoco", "the MuJoCo twin")
        self.ground = ground
        self.rock = rock
        self.physics = physics
        self.arm = arm
        self.model: Any = build_model(ground, rock, physics, arm)
        self.data: Any = self._mj.MjData(self.model)
        name2id = self._mj.mj_name2id
        obj = self._mj.mjtObj
        self._rock_body = int(name2id(self.model, obj.mjOBJ_BODY, "rock"))
        self._rock_geom = int(name2id(self.model, obj.mjOBJ_GEOM, "rock"))
        self._tool_body = int(name2id(self.model, obj.mjOBJ_BODY, "tool"))
        self._pair_ground = int(name2id(self.model, obj.mjOBJ_PAIR, "rock_ground"))
        self._rock_qpos = int(self.model.jnt_qposadr[name2id(self.model, obj.mjOBJ_JOINT, "rock_free")])
        self._rock_qvel = int(self.model.jnt_dofadr[name2id(self.model, obj.mjOBJ_JOINT, "rock_free")])
        self._tool_qpos = int(self.model.jnt_qposadr[name2id(self.model, obj.mjOBJ_JOINT, "tool_push")])
        self._tool_qvel = int(self.model.jnt_dofadr[name2id(self.model, obj.mjOBJ_JOINT, "tool_push")])
        self._sensor_force = int(self.model.sensor_adr[name2id(self.model, obj.mjOBJ_SENSOR, "ft_force")])
        self._sensor_torque = int(self.model.sensor_adr[name2id(self.model, obj.mjOBJ_SENSOR, "ft_torque")])
        self.frame: PushFrame | None = None
        self._sliding = False
        self._set_mu(physics.mu_static)

    def __enter__(self) -> PushTwin:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        """Drop the model and data (MuJoCo frees them with the Python objects)."""
        self.model = None
        self.data = None

    def reset(self) -> None:
        """Back to the state just after construction (``mj_resetData``: time 0, no warm start, the
        arm not placed): one compiled model serves several twins in turn (an ensemble's members)."""
        self._mj.mj_resetData(self.model, self.data)
        self.frame = None
        self._sliding = False
        self._set_mu(self.physics.mu_static)

    def set_friction(self, mu_static: float, mu_kinetic: float) -> None:
        """Use other rock-ground friction coefficients from now on (no recompiling: the pair's
        friction is switched each step anyway)."""
        self.physics = dataclasses.replace(self.physics, mu_static=float(mu_static),
                                           mu_kinetic=float(mu_kinetic))
        self._set_mu(self.physics.mu_kinetic if self._sliding else self.physics.mu_static)

    def set_rock_mass(self, mass_kg: float) -> None:
        """Give the rock another mass (the inertia scaled with it, the shape kept) on the compiled
        model; ``mj_setConst`` then recomputes what the compiler derives from masses (the solver's
        inverse weights, the mean inertia), so the twin behaves as one compiled with that mass."""
        if not mass_kg > 0:
            raise SimError(f"rock {self.rock.name!r}: mass must be positive; got {mass_kg}")
        b = self._rock_body
        ratio = float(mass_kg) / float(self.model.body_mass[b])
        if ratio == 1.0:
            return
        self.model.body_mass[b] = float(mass_kg)
        self.model.body_inertia[b] *= ratio
        self._mj.mj_setConst(self.model, self.data)
        self.rock = dataclasses.replace(self.rock, mass_kg=float(mass_kg))

    # -- rock -------------------------------------------------------------------------------------
    def _set_mu(self, mu: float) -> None:
        self.model.pair_friction[self._pair_ground, 0:2] = mu

    def place_rock(self, position_m: npt.ArrayLike, quat_xyzw: npt.ArrayLike) -> None:
        """Put the rock's body (its centroid) at ``position_m`` with orientation ``quat_xyzw``, at rest."""
        q = mujoco_quat(quat_xyzw)
        self.data.qpos[self._rock_qpos: self._rock_qpos + 3] = np.asarray(position_m, dtype=np.float64)
        self.data.qpos[self._rock_qpos + 3: self._rock_qpos + 7] = q / np.linalg.norm(q)
        self.data.qvel[self._rock_qvel: self._rock_qvel + 6] = 0.0
        self._sliding = False
        self._set_mu(self.physics.mu_static)
        self._mj.mj_forward(self.model, self.data)

    def _rock_qpos_pose(self) -> tuple[FloatArray, FloatArray]:
        """(position (3,), MuJoCo's quaternion (w, x, y, z)) of the rock's body: copies of ``qpos``."""
        q = self.data.qpos[self._rock_qpos: self._rock_qpos + 7]
        return np.array(q[:3], dtype=np.float64), np.array(q[3:], dtype=np.float64)

    def rock_pose(self) -> tuple[FloatArray, FloatArray]:
        """(position (3,), quaternion (x, y, z, w)) of the rock's body in the world."""
        pos, quat = self._rock_qpos_pose()
        return pos, from_mujoco_quat(quat)

    def rock_vertices_world(self) -> FloatArray:
        """The rock's hull vertices (n, 3) at its current pose."""
        pos, quat = self._rock_qpos_pose()
        return np.asarray(self.rock.vertices_m @ mujoco_rotation(quat).T + pos, dtype=np.float64)

    def rock_speed(self) -> tuple[float, float]:
        """(|v| m/s, |w| rad/s) of the rock."""
        v = self.data.qvel[self._rock_qvel: self._rock_qvel + 6]
        return float(np.linalg.norm(v[:3])), float(np.linalg.norm(v[3:]))

    def settle(self, timeout_s: float | None = None, check_every: int = 10) -> SettleResult:
        """Step (friction at ``mu_static``) until the rock's |v| and |w| stay under the settle
        thresholds for ``settle_hold_s`` (or, with ``settle_drift_m``, it stays put that long), or
        ``timeout_s`` (default ``settle_timeout_s``) passes."""
        p = self.physics
        timeout = p.settle_timeout_s if timeout_s is None else timeout_s
        self._set_mu(p.mu_static)
        dt = float(self.model.opt.timestep)
        n_max = round(timeout / dt)
        hold_steps = round(p.settle_hold_s / dt)
        still = 0
        steps = 0
        settled = False
        ref_pos, ref_quat = self._rock_qpos_pose()
        ref_step = 0
        while steps < n_max:
            self._mj.mj_step(self.model, self.data, check_every)
            steps += check_every
            v, w = self.rock_speed()
            if not (np.isfinite(v) and np.isfinite(w)):
                raise SimError(f"rock {self.rock.name!r}: the simulation diverged while settling")
            if v < p.settle_speed_m_s and w < p.settle_omega_rad_s:
                still += check_every
                if still >= hold_steps:
                    settled = True
                    break
            else:
                still = 0
            if p.settle_drift_m > 0:
                pos, quat = self._rock_qpos_pose()
                turn = 2.0 * float(np.arccos(min(1.0, abs(float(np.dot(quat, ref_quat))))))
                if float(np.linalg.norm(pos - ref_pos)) > p.settle_drift_m or turn > p.settle_drift_m / 0.1:
                    ref_pos, ref_quat, ref_step = pos, quat, steps
                elif steps - ref_step >= max(hold_steps, round(_DRIFT_WINDOW_S / dt)):
                    settled = True
                    break
        pos, quat = self.rock_pose()
        return SettleResult(settled=settled, time_s=steps * dt, position_m=pos, quat_xyzw=quat)

    # -- arm --------------------------------------------------------------------------------------
    def place_arm(self, frame: PushFrame) -> None:
        """Move the arm's push frame (a mocap body) to ``frame``; the tool sits at its origin at rest."""
        self.frame = frame
        self.data.mocap_pos[0] = frame.origin_m
        self.data.mocap_quat[0] = mujoco_quat(matrix_to_quaternion(frame.rotation))
        # Start in static equilibrium (the tool's weight on the actuators' springs): no start transient.
        weight = frame.rotation.T @ (self.arm.tool_mass_kg * np.asarray(self.model.opt.gravity))
        gains = np.array([self.arm.kp_n_m, self.arm.hold_kp_n_m, self.arm.hold_kp_n_m])
        self.data.qpos[self._tool_qpos: self._tool_qpos + 3] = weight / gains
        self.data.qvel[self._tool_qvel: self._tool_qvel + 3] = 0.0
        self.data.ctrl[:] = 0.0
        self._mj.mj_forward(self.model, self.data)

    def push(self, targets_m: npt.ArrayLike, record_every: int = 2, *, force_only: bool = False) -> PushTrace:
        """Drive the tool through ``targets_m`` (n_steps, 3): per-step position targets of the push,
        lateral and normal joints in the push frame (metres from the frame's origin). Records every
        ``record_every`` steps (2 at a 1 ms step: the F/T sensor's 500 Hz). ``force_only`` records
        the time, the sensor's force and the friction state only (the other fields are empty, shape
        (0, ...)): what a replay compares, at a fraction of the per-step cost."""
        if self.frame is None:
            raise SimError("place the arm (PushTwin.place_arm) before pushing")
        targets = np.asarray(targets_m, dtype=np.float64)
        if targets.ndim != 2 or targets.shape[1] != 3:
            raise SimError(f"push targets must have shape (n_steps, 3); got {targets.shape}")
        p = self.physics
        m, d = self.model, self.data
        mj_step = self._mj.mj_step
        n = targets.shape[0]
        k = n // record_every
        kk = 0 if force_only else k
        out_t = np.empty(k)
        out_f = np.empty((k, 3))
        out_tq = np.empty((kk, 3))
        out_tool = np.empty((kk, 3))
        out_rock = np.empty((kk, 3))
        out_quat = np.empty((kk, 4))
        out_act = np.empty(kk)
        out_slide = np.empty(k, dtype=bool)
        qv = d.qvel
        i0 = self._rock_qvel
        sliding = self._sliding
        mu_s, mu_k = p.mu_static, p.mu_kinetic
        slip2, stick2 = p.slip_speed_m_s**2, p.stick_speed_m_s**2
        friction = m.pair_friction[self._pair_ground]
        friction[0:2] = mu_k if sliding else mu_s
        sf, st = self._sensor_force, self._sensor_torque
        dt = float(m.opt.timestep)
        j = 0
        for i in range(n):
            d.ctrl[0:3] = targets[i]
            mj_step(m, d)
            v2 = qv[i0] * qv[i0] + qv[i0 + 1] * qv[i0 + 1] + qv[i0 + 2] * qv[i0 + 2]
            if sliding and v2 < stick2:
                sliding = False
                friction[0:2] = mu_s
            elif not sliding and v2 > slip2:
                sliding = True
                friction[0:2] = mu_k
            if (i + 1) % record_every == 0 and j < k:
                out_t[j] = (i + 1) * dt
                out_f[j] = d.sensordata[sf: sf + 3]
                out_slide[j] = sliding
                if force_only:
                    j += 1
                    continue
                out_tq[j] = d.sensordata[st: st + 3]
                out_tool[j] = d.xpos[self._tool_body]
                out_rock[j] = d.qpos[self._rock_qpos: self._rock_qpos + 3]
                out_quat[j] = d.qpos[self._rock_qpos + 3: self._rock_qpos + 7]
                out_act[j] = d.actuator_force[0]
                j += 1
        self._sliding = sliding
        if not np.all(np.isfinite(out_f)):
            raise SimError(f"rock {self.rock.name!r}: the simulation diverged during the push")
        return PushTrace(time_s=out_t, force_n=out_f, torque_nm=out_tq, tool_m=out_tool, rock_m=out_rock,
                         rock_quat_xyzw=from_mujoco_quat(out_quat), actuator_force_n=out_act,
                         sliding=out_slide)

    # -- rays -------------------------------------------------------------------------------------
    def cast_rays(self, origin_m: npt.ArrayLike, directions: npt.ArrayLike, cutoff_m: float
                  ) -> tuple[FloatArray, npt.NDArray[np.int32], FloatArray]:
        """Cast rays from ``origin_m`` along ``directions`` (n, 3) (not normalised: distances are in
        units of each direction's length) against the rock and the ray-cast ground. Returns
        (distance (n,), NaN for no hit; geom id (n,), -1 for none; unit normals (n, 3))."""
        dirs = np.ascontiguousarray(np.asarray(directions, dtype=np.float64).reshape(-1, 3))
        nray = dirs.shape[0]
        dist = np.empty(nray)
        geom = np.empty(nray, dtype=np.int32)
        normal = np.empty(nray * 3)
        self._mj.mj_multiRay(self.model, self.data, np.asarray(origin_m, dtype=np.float64), dirs.ravel(),
                             RAY_GROUPS, 1, -1, geom, dist, normal, nray, float(cutoff_m))
        dist = np.where(geom >= 0, dist, np.nan)
        return dist, geom, normal.reshape(nray, 3)

    @property
    def rock_geom_id(self) -> int:
        return self._rock_geom

    def ray_to_rock(self, origin_m: npt.ArrayLike, direction: npt.ArrayLike) -> float:
        """Distance along the unit ``direction`` from ``origin_m`` to the rock's surface (NaN if missed)."""
        groups = np.array([0, 1, 0, 0, 0, 0], dtype=np.uint8)
        gid = np.zeros(1, dtype=np.int32)
        dist = self._mj.mj_ray(self.model, self.data, np.asarray(origin_m, dtype=np.float64),
                               np.asarray(direction, dtype=np.float64), groups, 0, -1, gid)
        return float(dist) if dist >= 0 else float("nan")
