"""The push the twin's arm performs: taken from the log, never re-planned from the twin.

With a logged end-effector trajectory (:func:`command_from_poses`) the push frame is the tool's
logged frame at the start, and the per-step command of the compliant push axis is reconstructed
from what the arm logged: a position-controlled arm with stiffness ``kp_n_m`` deflects by its force
over ``kp_n_m``, so the command is the tool's position plus ``(f + kv v) / kp`` (the tared force along
the axis, the tool's speed). That recovers the arm's smooth commanded motion even through a breakaway,
where the tool itself jumps. Where the logged force sits at the arm's force cap the deflection is
unknown; the command is then led ``saturation_lead_m`` ahead so a twin that also holds the rock
stays at the cap. Without a trajectory (:func:`predetermined_command`) the configured
predetermined push of :mod:`workbench.twin.push` (the replay's ``arm``) is placed by the twin's rock
and ground.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from workbench.decode import quaternion_to_matrix
from workbench.replay.compare import moving_average
from workbench.replay.params import ReplayParams
from workbench.twin import PushFrame, PushTwin, plan_push_frame, push_targets

__all__ = ["CommandSource", "PushCommand", "command_from_poses", "predetermined_command"]

FloatArray = npt.NDArray[np.float64]
CommandSource = Literal["poses", "predetermined"]
GRAVITY = np.array([0.0, 0.0, -9.81])


@dataclass(frozen=True)
class PushCommand:
    """The arm's push: its ``frame`` in the twin's world, per-step joint targets ``targets_m``
    (n_steps, 3) in that frame, and ``start_ns``: the time (logged poses' clock) at which step 0
    begins, so step i ends at ``start_ns + (i + 1) * dt``."""

    frame: PushFrame
    targets_m: FloatArray
    start_ns: int
    source: CommandSource


def _static_offset(rotation: FloatArray, params: ReplayParams) -> FloatArray:
    """Joint deflection (3,) of the tool at rest under its weight (as :meth:`PushTwin.place_arm` sets)."""
    arm = params.arm
    weight = rotation.T @ (arm.tool_mass_kg * GRAVITY)
    return np.asarray(weight / np.array([arm.kp_n_m, arm.hold_kp_n_m, arm.hold_kp_n_m]), dtype=np.float64)


def command_from_poses(
    stamp_ns: npt.ArrayLike,
    position_m: npt.ArrayLike,
    quat_xyzw: npt.ArrayLike,
    world_from_base: npt.ArrayLike,
    wrench_ns: npt.ArrayLike,
    force_n: npt.ArrayLike,
    params: ReplayParams,
) -> PushCommand:
    """The command that reproduces a logged push.

    ``stamp_ns`` (n,), ``position_m`` (n, 3), ``quat_xyzw`` (n, 4): the tool's logged poses in the
    robot frame, over the push; ``world_from_base`` (4, 4) takes them to the twin's world;
    ``wrench_ns`` (m,) and ``force_n`` (m, 3): the F/T samples in the tool frame (x the push axis),
    used for the arm's deflection (tared on the first ``tare_s`` of the push).
    """
    t = np.asarray(stamp_ns, dtype=np.int64)
    order = np.argsort(t, kind="stable")
    t = t[order]
    pos = np.asarray(position_m, dtype=np.float64)[order]
    q = np.asarray(quat_xyzw, dtype=np.float64)[order]
    w2b = np.asarray(world_from_base, dtype=np.float64)
    r_base = quaternion_to_matrix(q[0])
    rotation = w2b[:3, :3] @ r_base
    pos_w = pos @ w2b[:3, :3].T + w2b[:3, 3]
    first = pos_w[0]
    origin = first - rotation @ _static_offset(rotation, params)
    local = (pos_w - first) @ rotation  # joint positions relative to the rest pose
    wt = np.asarray(wrench_ns, dtype=np.int64)
    f = np.asarray(force_n, dtype=np.float64)
    tare_win = (wt >= t[0]) & (wt <= t[0] + round(params.tare_s * 1e9))
    tare = np.median(f[tare_win], axis=0) if np.count_nonzero(tare_win) >= 3 else f[:1].mean(axis=0)
    ft = f - tare
    rel_s = (t - t[0]) / 1e9
    f_at = np.column_stack(
        [
            np.interp((t - wt[0]).astype(np.float64), (wt - wt[0]).astype(np.float64), ft[:, k])
            for k in range(3)
        ]
    )
    speed = np.column_stack(
        [np.gradient(local[:, k], rel_s) if len(rel_s) > 1 else np.zeros(len(rel_s)) for k in range(3)]
    )
    arm = params.arm
    gains = np.array([arm.kp_n_m, arm.hold_kp_n_m, arm.hold_kp_n_m])
    damping = np.array([arm.kv_n_s_m, arm.hold_kv_n_s_m, arm.hold_kv_n_s_m])
    command = local + (f_at + damping * speed) / gains
    held = f_at[:, 0] >= params.saturation_fraction * arm.force_limit_n
    command[held, 0] = np.maximum(
        command[held, 0], local[held, 0] + arm.force_limit_n / arm.kp_n_m + params.saturation_lead_m
    )
    # The commanded motion is smooth; the reconstruction carries the sensor's noise over kp.
    if len(rel_s) > 2 and params.command_smooth_s > 0:
        window = max(1, round(params.command_smooth_s / float(np.median(np.diff(rel_s)))))
        command = np.column_stack([moving_average(command[:, k], window) for k in range(3)])
    dt_ns = round(params.physics.timestep_s * 1e9)
    n_steps = max(1, int((t[-1] - t[0]) // dt_ns))
    step_end = (np.arange(n_steps, dtype=np.float64) + 1.0) * dt_ns
    targets = np.column_stack(
        [np.interp(step_end, (t - t[0]).astype(np.float64), command[:, k]) for k in range(3)]
    )
    return PushCommand(
        frame=PushFrame(origin_m=origin, rotation=rotation),
        targets_m=targets,
        start_ns=int(t[0]),
        source="poses",
    )


def predetermined_command(
    twin: PushTwin, normal: npt.ArrayLike, heading_rad: float, params: ReplayParams, start_ns: int = 0
) -> PushCommand:
    """The predetermined push of the replay's ``arm``, placed for the twin's settled rock and the
    ground ``normal``, heading ``heading_rad`` in the twin's world (0: the robot's forward axis)."""
    frame, _ = plan_push_frame(twin, heading_rad, normal, params.arm)
    return PushCommand(
        frame=frame,
        targets_m=push_targets(params.arm, params.physics.timestep_s),
        start_ns=start_ns,
        source="predetermined",
    )
