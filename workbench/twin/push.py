"""The predetermined push: where the arm's push frame goes and how the tool moves in it (the
simulator's push, and a replay's when the log has no end-effector trajectory).

The push axis runs along the ground (the horizontal push heading projected onto the plane normal
to the ground), through the rock's centre of mass at ``push_height_fraction`` of the rock's height
above the ground. The tool starts ``approach_gap_m`` short of the rock's surface, holds
``hold_before_s`` (the window a real F/T sensor is tared on), travels
``approach_gap_m + push_distance_m`` at ``push_speed_m_s`` (speeding up and slowing down over
0.1 s), and holds ``hold_after_s``.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from workbench.core import SimError
from workbench.twin.config import ArmConfig
from workbench.twin.pushtwin import PushFrame, PushTwin

__all__ = ["coulomb_push_force_n", "plan_push_frame", "push_axis", "push_targets"]

_RAMP_S = 0.1

FloatArray = npt.NDArray[np.float64]


def push_axis(heading_rad: float, normal: npt.ArrayLike) -> FloatArray:
    """Unit vector along the ground (normal to ``normal``) whose horizontal heading is ``heading_rad``."""
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    u = np.array([np.cos(heading_rad), np.sin(heading_rad), 0.0])
    d = u - np.dot(u, n) * n
    return np.asarray(d / np.linalg.norm(d), dtype=np.float64)


def plan_push_frame(twin: PushTwin, heading_rad: float, normal: npt.ArrayLike, arm: ArmConfig
                    ) -> tuple[PushFrame, float]:
    """Push frame for the twin's rock at its current pose and the ground normal under it.

    Returns (frame, push height above the ground in m). Raises :class:`SimError` when the push line
    misses the rock."""
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    d = push_axis(heading_rad, n)
    y = np.cross(n, d)
    verts = twin.rock_vertices_world()
    com, _ = twin.rock_pose()
    heights = verts @ n
    bottom = float(heights.min())
    rock_height = float(heights.max()) - bottom
    h_push = max(arm.tool_radius_m + 0.005, arm.push_height_fraction * rock_height)
    line_point = com + (bottom + h_push - float(com @ n)) * n
    back = 3.0 * twin.rock.radius_m + 0.1
    dist = twin.ray_to_rock(line_point - back * d, d)
    if not np.isfinite(dist):
        raise SimError(f"rock {twin.rock.name!r}: the push line at {h_push:.3f} m above the ground misses "
                       "the rock")
    contact = line_point - back * d + dist * d
    origin = contact - (arm.approach_gap_m + arm.tool_radius_m) * d
    return PushFrame(origin_m=origin, rotation=np.column_stack([d, y, n])), h_push


def push_targets(arm: ArmConfig, timestep_s: float) -> FloatArray:
    """Per-step joint targets (n_steps, 3) of the predetermined push in the push frame."""
    travel = arm.approach_gap_m + arm.push_distance_m
    n_hold0 = round(arm.hold_before_s / timestep_s)
    n_ramp = max(1, round(_RAMP_S / timestep_s))
    n_cruise = max(0, round(travel / arm.push_speed_m_s / timestep_s) - n_ramp)
    n_hold1 = round(arm.hold_after_s / timestep_s)
    # Trapezoidal speed: ramps of 0.1 s up and down (an arm does not jump to speed).
    ramp = (np.arange(n_ramp) + 0.5) / n_ramp
    speed = np.concatenate([ramp, np.ones(n_cruise), ramp[::-1]])
    moving = np.cumsum(speed) * (travel / speed.sum())
    push = np.concatenate([np.zeros(n_hold0), moving, np.full(n_hold1, travel)])
    out = np.zeros((push.size, 3))
    out[:, 0] = push
    return out


def coulomb_push_force_n(mass_kg: float, mu: float, slope_rad: float, gravity_m_s2: float = 9.81) -> float:
    """Coulomb force to slide a block along a slope, pushed parallel to it: m g (mu cos a + sin a),
    with ``slope_rad`` signed along the push (positive uphill). Zero or less means it slides alone."""
    return float(mass_kg * gravity_m_s2 * (mu * np.cos(slope_rad) + np.sin(slope_rad)))
