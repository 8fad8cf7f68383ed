"""The twin's contact physics reproduces Coulomb friction (box on an inclined plane, frictionless tool)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from workbench.decode import matrix_to_quaternion
from workbench.twin import (
    ArmConfig,
    PhysicsConfig,
    PlaneGround,
    PushTwin,
    box_rock,
    coulomb_push_force_n,
    plan_push_frame,
    push_axis,
    push_targets,
)

BOX_HALF = (0.1, 0.1, 0.05)
# A stiff arm without a force cap, to reach the plateau of heavy boxes within the push.
STIFF_ARM = ArmConfig(kp_n_m=20000.0, kv_n_s_m=200.0, force_limit_n=2000.0, push_height_fraction=0.5,
                      push_distance_m=0.15)


@dataclass(frozen=True)
class Push:
    plateau_n: float
    peak_n: float
    displacement_m: float
    settled: bool


def push_box(mass_kg: float, mu: float, slope_rad: float, uphill: bool, downhill_heading_rad: float = 0.0,
             arm: ArmConfig = STIFF_ARM, mu_kinetic: float | None = None) -> Push:
    """Settle a box on a plane sloping down towards ``downhill_heading_rad`` and push it up or down the
    slope with a frictionless tool; the plateau is the tared push-axis force over the last second of
    the move."""
    physics = PhysicsConfig(mu_static=mu, mu_kinetic=mu if mu_kinetic is None else mu_kinetic, tool_mu=0.0)
    ground = PlaneGround.inclined(slope_rad, downhill_heading_rad)
    normal = np.asarray(ground.normal)
    down = push_axis(downhill_heading_rad, normal)
    rotation = np.column_stack([down, np.cross(normal, down), normal])
    with PushTwin(ground, box_rock("box", BOX_HALF, mass_kg), physics, arm) as twin:
        twin.place_rock(normal * (BOX_HALF[2] + 0.0005), matrix_to_quaternion(rotation))
        settled = twin.settle(timeout_s=1.0).settled
        heading = downhill_heading_rad + (math.pi if uphill else 0.0)
        frame, _ = plan_push_frame(twin, heading, normal, arm)
        twin.place_arm(frame)
        trace = twin.push(push_targets(arm, physics.timestep_s))
    force = trace.force_n[:, 0]
    force = force - force[(trace.time_s > 0.1) & (trace.time_s < arm.hold_before_s)].mean()
    move_end = arm.hold_before_s + (arm.approach_gap_m + arm.push_distance_m) / arm.push_speed_m_s
    window = (trace.time_s > move_end - 1.2) & (trace.time_s < move_end - 0.2)
    return Push(plateau_n=float(force[window].mean()), peak_n=float(force.max()),
                displacement_m=float(np.linalg.norm(trace.rock_m[-1] - trace.rock_m[0])), settled=settled)


CASES = [(m, mu, deg) for m in (0.5, 5.12, 37.75) for mu in (0.3, 0.6, 0.9) for deg in (0.0, 10.0, 20.0)
         if mu > math.tan(math.radians(deg))]


@pytest.mark.parametrize(("mass_kg", "mu", "slope_deg"), CASES)
def test_plateau_push_force_matches_coulomb_uphill_and_downhill(mass_kg: float, mu: float,
                                                                  slope_deg: float) -> None:
    a = math.radians(slope_deg)
    for uphill in (True, False):
        expected = coulomb_push_force_n(mass_kg, mu, a if uphill else -a)
        got = push_box(mass_kg, mu, a, uphill)
        assert got.settled
        assert got.plateau_n == pytest.approx(expected, rel=0.01), ("uphill" if uphill else "downhill")


def test_push_force_does_not_depend_on_the_push_direction_in_the_plane() -> None:
    # (With MuJoCo's default pyramidal cone both spreads are 20 to 30 %.)
    # The whole slope turned about the vertical ...
    sloped = [push_box(5.12, 0.6, math.radians(15), True, math.radians(h)).plateau_n
              for h in (0.0, 30.0, 45.0, 60.0, 135.0, 250.0)]
    assert max(sloped) - min(sloped) <= 0.005 * np.mean(sloped)
    # ... and on flat ground, the box and the push turned together.
    flat = [push_box(5.12, 0.6, 0.0, True, math.radians(h)).plateau_n for h in (0.0, 20.0, 45.0, 80.0)]
    assert max(flat) - min(flat) <= 0.005 * np.mean(flat)


def test_a_box_that_slides_by_itself_needs_no_push_force() -> None:
    # mu 0.3 < tan 20 deg: the box slides away from the tool, which never has to push.
    got = push_box(2.0, 0.3, math.radians(20), uphill=False)
    assert not got.settled
    assert got.peak_n < 0.5
    assert got.displacement_m > 0.5


def test_the_breakaway_peak_follows_static_and_the_plateau_kinetic_friction() -> None:
    arm = ArmConfig(kp_n_m=1000.0, force_limit_n=200.0, push_height_fraction=0.5, push_distance_m=0.25)
    got = push_box(2.0, 0.6, math.radians(10), uphill=True, arm=arm, mu_kinetic=0.5)
    a = math.radians(10)
    assert got.peak_n == pytest.approx(coulomb_push_force_n(2.0, 0.6, a), rel=0.1)
    assert got.plateau_n == pytest.approx(coulomb_push_force_n(2.0, 0.5, a), rel=0.02)
    assert got.peak_n > got.plateau_n


MASSES = (0.5, 0.78, 1.2, 5.12, 8.85)
LIMIT_CASES = [(m, mu, deg) for m in MASSES for mu in (0.4, 0.6, 0.8)
               for deg in (-15.0, -8.0, 0.0, 8.0, 15.0)]


def test_with_the_20_n_limit_moved_agrees_with_coulomb_away_from_the_limit() -> None:
    arm = ArmConfig(kp_n_m=1000.0, force_limit_n=20.0, push_height_fraction=0.5)
    checked = 0
    for mass, mu, deg in LIMIT_CASES:
        a = math.radians(deg)
        required = coulomb_push_force_n(mass, mu, a)
        if abs(required - arm.force_limit_n) < 0.1 * arm.force_limit_n:
            continue
        got = push_box(mass, mu, abs(a), uphill=deg > 0, arm=arm)
        assert got.settled
        moved = got.displacement_m > arm.moved_threshold_m
        assert moved == (required < arm.force_limit_n), (mass, mu, deg, required, got)
        checked += 1
    assert checked >= 60


@pytest.mark.parametrize("drift_m", [0.0, 0.0005])
def test_a_box_sliding_down_a_steep_slope_never_counts_as_settled(drift_m: float) -> None:
    # The drift test (for twins whose flat faces chatter in place) must not take a slow slide for rest.
    slope = math.radians(35.0)  # tan 35 deg = 0.70 > mu 0.6: it slides
    physics = PhysicsConfig(mu_static=0.6, mu_kinetic=0.5, tool_mu=0.0, settle_drift_m=drift_m)
    ground = PlaneGround.inclined(slope, 0.0)
    normal = np.asarray(ground.normal)
    down = push_axis(0.0, normal)
    rotation = np.column_stack([down, np.cross(normal, down), normal])
    with PushTwin(ground, box_rock("box", BOX_HALF, 2.0), physics, STIFF_ARM) as twin:
        twin.place_rock(normal * (BOX_HALF[2] + 0.0005), matrix_to_quaternion(rotation))
        assert not twin.settle(timeout_s=1.0).settled


def test_with_the_drift_test_a_box_at_rest_settles_as_before() -> None:
    ground = PlaneGround.inclined(math.radians(10.0), 0.0)
    normal = np.asarray(ground.normal)
    down = push_axis(0.0, normal)
    rotation = np.column_stack([down, np.cross(normal, down), normal])
    times = []
    for drift_m in (0.0, 0.0005):
        physics = PhysicsConfig(settle_drift_m=drift_m)
        with PushTwin(ground, box_rock("box", BOX_HALF, 2.0), physics, STIFF_ARM) as twin:
            twin.place_rock(normal * (BOX_HALF[2] + 0.0005), matrix_to_quaternion(rotation))
            result = twin.settle(timeout_s=2.0)
            assert result.settled
            times.append(result.time_s)
    assert times[1] <= times[0]
