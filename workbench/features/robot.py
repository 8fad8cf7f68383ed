"""Robot capability profiles: what the robot can step over, push, or must leave alone.

The default describes a Unitree Go2 quadruped carrying a Unitree D1 arm.
"""

from __future__ import annotations

from dataclasses import dataclass

from workbench.core.params import Interval, validate_dataclass

__all__ = ["STANDARD_GRAVITY_M_S2", "RobotProfile"]

STANDARD_GRAVITY_M_S2 = 9.80665

_POS = Interval(float, 0, None, closed="neither")
_CONSTRAINTS = {
    "body_length_m": _POS, "body_width_m": _POS, "body_height_m": _POS,
    "max_hoof_elevation_m": _POS, "step_length_m": _POS, "inter_foot_distance_m": _POS,
    "max_arm_force_n": _POS, "friction_coefficient": _POS, "rock_density_kg_m3": _POS,
    "box_fill_ratio": Interval(float, 0, 1, closed="right"),
    "min_obstacle_height_m": Interval(float, 0, None, closed="left"),
    "max_obstacle_footprint_m": _POS, "max_obstacle_height_m": _POS,
}


@dataclass(frozen=True)
class RobotProfile:
    """Body and arm of the robot, and the obstacle sizes it cares about (metres, newtons).

    Body: Go2 standing ``0.70 x 0.31 x 0.40 m``, lifts a foot ``0.16 m``, strides ``0.30 m``, feet
    ``0.28 m`` apart sideways; the D1 arm pushes with at most ``20 N``.

    Obstacle filter (:meth:`admits`): lower than ``min_obstacle_height_m`` (a quarter of the hoof
    elevation) is terrain texture the feet land on unnoticed; a footprint longer or wider than
    ``max_obstacle_footprint_m`` (a body length plus a stride) or taller than
    ``max_obstacle_height_m`` (twice the body height) is a boulder or a terrain step, not a rock to push.

    Pushing capability (:attr:`pushable_box_volume_m3`): the arm moves a rock of mass
    ``F / (mu g)`` on flat ground; with rock density ``rho`` and a rock filling ``box_fill_ratio`` of
    its bounding box (0.52 for an ellipsoid) that is a bounding box of ``F / (mu g rho fill)`` m^3.
    ``friction_coefficient`` and ``rock_density_kg_m3`` describe the expected terrain and rocks.

    ``friction_coefficient`` (mu, default 0.6) is this profile's assumption for dry rock on
    compacted ground, not a measured value; the simulator's terrain uses static 0.4 and kinetic 0.3
    (``[sim.physics] mu_static`` / ``mu_kinetic``, :class:`~workbench.twin.PhysicsConfig`), so on
    simulated campaigns the default profile expects 1.5 times the friction there is and its VPP
    capability constant is 2/3 of what the simulated arm can push (0.0025 m^3 of box instead of
    0.0038). Every field is set in the ``[features.robot]`` section of the TOML config (e.g.
    ``friction_coefficient = 0.4`` to match the simulator); like every feature parameter it changes
    the feature config hash, so ``workbench features`` recomputes the obstacles under it.
    """

    name: str = "go2-d1"
    body_length_m: float = 0.70
    body_width_m: float = 0.31
    body_height_m: float = 0.40
    max_hoof_elevation_m: float = 0.16
    step_length_m: float = 0.30
    inter_foot_distance_m: float = 0.28
    max_arm_force_n: float = 20.0
    friction_coefficient: float = 0.6
    rock_density_kg_m3: float = 2700.0
    box_fill_ratio: float = 0.5
    min_obstacle_height_m: float = 0.04
    max_obstacle_footprint_m: float = 1.0
    max_obstacle_height_m: float = 0.8

    def __post_init__(self) -> None:
        validate_dataclass(self, _CONSTRAINTS, prefix="robot.")

    @property
    def pushable_box_volume_m3(self) -> float:
        """Bounding-box volume (m^3) of the heaviest rock the arm can slide on flat ground."""
        mass_kg = self.max_arm_force_n / (self.friction_coefficient * STANDARD_GRAVITY_M_S2)
        return mass_kg / (self.rock_density_kg_m3 * self.box_fill_ratio)

    def admits(self, size_m: tuple[float, float, float]) -> bool:
        """Whether an obstacle with box size ``(dx, dy, dz)`` is one the robot should consider."""
        dx, dy, dz = size_m
        return (dz >= self.min_obstacle_height_m and max(dx, dy) <= self.max_obstacle_footprint_m
                and dz <= self.max_obstacle_height_m)
