"""The twin's parameters, shared by the campaign simulator and by replays: the solver and contact
settings (:class:`PhysicsConfig`), the arm and its push (:class:`ArmConfig`), and the study's rock
table (:data:`STUDY_ROCKS`, the one place the boulders' masses are declared).

The simulator nests them in its ``SimConfig`` (``[sim.physics]``, ``[sim.arm]``, ``[[sim.rocks.table]]``)
and a replay's parameter file in its ``ReplayParams`` (``[replay.physics]``, ``[replay.arm]``): the
same classes, so the same names. Every value has a default (the study's where the study gives one,
TWIN.md's measured settings for the solver) and a declared range checked on construction. Units
live in the names.
"""

from __future__ import annotations

from dataclasses import dataclass

from workbench.core import ConfigError, Interval, validate_dataclass

__all__ = ["STUDY_ROCKS", "ArmConfig", "PhysicsConfig", "RockClass"]

_POS = Interval(float, 0, None, closed="neither")
_NONNEG = Interval(float, 0, None)


@dataclass(frozen=True)
class RockClass:
    """One boulder of the table: ``name`` (used in file names), scale factors of the template
    along x, y, z, and the mass in kg (from the table, never from a density)."""

    name: str
    scale: tuple[float, float, float]
    mass_kg: float

    def __post_init__(self) -> None:
        validate_dataclass(self, {"mass_kg": _POS}, prefix=f"rocks.table[{self.name}].")
        if not self.name.isidentifier():
            raise ConfigError(f"rock name must be a plain identifier (it goes into file names); got "
                              f"{self.name!r}")
        if min(self.scale) <= 0:
            raise ConfigError(f"rock {self.name!r}: scale factors must be positive; got {self.scale!r}")


STUDY_ROCKS: tuple[RockClass, ...] = (
    RockClass("rock0", (1.0, 1.0, 1.0), 37.75),
    RockClass("rock1", (0.6, 0.6, 0.6), 8.85),
    RockClass("rock2", (0.5, 0.5, 0.5), 5.12),
    RockClass("rock3", (0.3, 0.3, 0.4), 1.20),
    RockClass("rock4", (0.25, 0.25, 0.4), 0.78),
    RockClass("rock5", (0.2, 0.2, 0.4), 0.5),
)
"""The study's six boulders (scale, mass). Relative masses are not proportional to the scale
volumes, so each rock carries its own mass."""


@dataclass(frozen=True)
class PhysicsConfig:
    """Solver and contact settings (TWIN.md: elliptic cone, impratio 10, 1 ms, implicitfast).

    Friction is switched each step between ``mu_static`` and ``mu_kinetic`` with hysteresis: the rock
    counts as sliding above ``slip_speed_m_s`` and as stuck again below ``stick_speed_m_s``.
    ``tool_mu`` is the tool-rock friction (0 gives a frictionless, condim 1 tool). A rock is settled
    when |v| < ``settle_speed_m_s`` and |w| < ``settle_omega_rad_s`` for ``settle_hold_s``; after
    ``settle_timeout_s`` the experiment is re-seeded (at most ``max_attempts`` placements).
    ``settle_drift_m`` > 0 also counts a rock as settled when over 0.5 s (or ``settle_hold_s`` if
    longer) it has moved less than that and turned less than ``settle_drift_m / 0.1 m`` radians,
    whatever its speeds:
    a hull with a flat face on a plane (a twin built from a cloud) can chatter in place at a few
    tenths of mm/s for ever. 0 (the simulator's default) keeps the speed test alone.

    The default rock-ground friction (0.4 static, 0.3 kinetic) puts the study's 5.12 kg rock at the
    arm's 20 N limit on flat ground (m g mu = 20.1 N): pushed uphill it holds, downhill it slides, so
    the campaign shows the slope deciding the outcome, as the study's uphill and downhill pushes
    did. The three lighter rocks always move, the two heavier ones never do.
    """

    timestep_s: float = 0.001
    impratio: float = 10.0
    mu_static: float = 0.4
    mu_kinetic: float = 0.3
    tool_mu: float = 0.2
    slip_speed_m_s: float = 0.004
    stick_speed_m_s: float = 0.001
    settle_speed_m_s: float = 0.001
    settle_omega_rad_s: float = 0.01
    settle_hold_s: float = 0.1
    settle_timeout_s: float = 5.0
    max_attempts: int = 8
    settle_drift_m: float = 0.0

    def __post_init__(self) -> None:
        validate_dataclass(self, {
            "timestep_s": Interval(float, 1e-4, 0.005), "impratio": Interval(float, 1, 100),
            "mu_static": Interval(float, 0, 3), "mu_kinetic": Interval(float, 0, 3),
            "tool_mu": Interval(float, 0, 3), "slip_speed_m_s": _POS, "stick_speed_m_s": _POS,
            "settle_speed_m_s": _POS, "settle_omega_rad_s": _POS, "settle_hold_s": _NONNEG,
            "settle_timeout_s": _POS, "max_attempts": Interval(int, 1, 100), "settle_drift_m": _NONNEG,
        }, prefix="physics.")
        if self.mu_kinetic > self.mu_static:
            raise ConfigError(f"'physics.mu_kinetic' ({self.mu_kinetic}) must not exceed "
                              f"'physics.mu_static' ({self.mu_static})")
        if self.stick_speed_m_s >= self.slip_speed_m_s:
            raise ConfigError("'physics.stick_speed_m_s' must be below 'physics.slip_speed_m_s' "
                              "(hysteresis)")


@dataclass(frozen=True)
class ArmConfig:
    """The arm's end effector and its predetermined push.

    The push axis is a compliant position actuator (``kp_n_m``, damping ``kv_n_s_m``) whose force is
    capped at ``force_limit_n`` (the arm's limit; rocks needing more do not move); the lateral and
    normal axes are stiff (``hold_kp_n_m``). The tool (a sphere of ``tool_radius_m``) starts
    ``approach_gap_m`` short of the rock, waits ``hold_before_s`` (the tare window), moves
    ``approach_gap_m + push_distance_m`` at ``push_speed_m_s`` along the ground's slope in the push
    direction, then holds ``hold_after_s``. The push line runs through the rock's centre of mass at
    ``push_height_fraction`` of the rock's height above the ground. ``reach_m`` is the horizontal
    distance from the robot base to the tool's start. A run counts as moved when the rock's centre
    moved more than ``moved_threshold_m`` (a third of the push: a rock that only rocks or tips in
    place under the capped force shifts its centre by up to about 4 cm).
    """

    kp_n_m: float = 1000.0
    kv_n_s_m: float = 20.0
    force_limit_n: float = 20.0
    hold_kp_n_m: float = 20000.0
    hold_kv_n_s_m: float = 300.0
    tool_mass_kg: float = 0.3
    tool_radius_m: float = 0.025
    approach_gap_m: float = 0.03
    push_distance_m: float = 0.15
    push_speed_m_s: float = 0.05
    hold_before_s: float = 0.5
    hold_after_s: float = 0.5
    push_height_fraction: float = 0.35
    reach_m: float = 0.7
    moved_threshold_m: float = 0.05
    ee_rate_hz: float = 100.0
    move_to_start_s: float = 1.0
    stow_position_m: tuple[float, float, float] = (0.35, 0.0, 0.45)

    def __post_init__(self) -> None:
        validate_dataclass(self, {
            "kp_n_m": _POS, "kv_n_s_m": _NONNEG, "force_limit_n": _POS, "hold_kp_n_m": _POS,
            "hold_kv_n_s_m": _NONNEG, "tool_mass_kg": _POS, "tool_radius_m": Interval(float, 0.002, 0.2),
            "approach_gap_m": _NONNEG, "push_distance_m": _POS, "push_speed_m_s": Interval(float, 1e-3, 1),
            "hold_before_s": _NONNEG, "hold_after_s": _NONNEG,
            "push_height_fraction": Interval(float, 0, 1, closed="neither"), "reach_m": _POS,
            "moved_threshold_m": _POS, "ee_rate_hz": Interval(float, 1, 1000),
            "move_to_start_s": _NONNEG,
        }, prefix="arm.")
