"""The simulator's rocks: low-poly hulls with a flat underside and the table's masses, resting on slopes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from workbench.decode import matrix_to_quaternion
from workbench.sim import RockConfig, make_rock
from workbench.twin import STUDY_ROCKS, ArmConfig, PhysicsConfig, PlaneGround, PushFrame, PushTwin, push_axis


@pytest.mark.parametrize("rock", STUDY_ROCKS, ids=lambda r: r.name)
def test_rocks_are_low_poly_hulls_with_the_table_mass_and_a_plausible_density(rock: object) -> None:
    cfg = RockConfig()
    for seed in range(5):
        shape = make_rock(rock, cfg, np.random.default_rng(seed))  # type: ignore[arg-type]
        assert shape.mass_kg == rock.mass_kg  # type: ignore[attr-defined]
        assert 8 <= len(shape.vertices_m) <= 21
        assert 1500.0 <= shape.density_kg_m3 <= 4000.0
        assert shape.density_kg_m3 == pytest.approx(cfg.density_kg_m3(rock), rel=1e-6)  # type: ignore[arg-type]
        # centred on the centroid, with at least three vertices on the flat underside
        bottom = shape.vertices_m[:, 2].min()
        assert np.count_nonzero(np.abs(shape.vertices_m[:, 2] - bottom) < 1e-9) >= 3


def test_rock_scale_stretches_the_template() -> None:
    cfg = RockConfig()
    big = make_rock(STUDY_ROCKS[0], cfg, np.random.default_rng(0))  # scale (1, 1, 1)
    tall = make_rock(STUDY_ROCKS[5], cfg, np.random.default_rng(0))  # scale (0.2, 0.2, 0.4), same draw
    assert np.divide(tall.extent_m, big.extent_m) == pytest.approx([0.2, 0.2, 0.4])
    assert tall.volume_m3 / big.volume_m3 == pytest.approx(0.2 * 0.2 * 0.4)


@pytest.mark.parametrize("rock", [STUDY_ROCKS[0], STUDY_ROCKS[3], STUDY_ROCKS[5]], ids=lambda r: r.name)
def test_a_rock_at_rest_on_a_slope_creeps_less_than_1p5_mm_in_5_s(rock: object) -> None:
    slope = math.radians(14)
    ground = PlaneGround.inclined(slope)
    normal = np.asarray(ground.normal)
    shape = make_rock(rock, RockConfig(), np.random.default_rng(1))  # type: ignore[arg-type]
    down = push_axis(0.0, normal)
    rotation = np.column_stack([down, np.cross(normal, down), normal])
    lift = -float((shape.vertices_m @ np.array([0.0, 0.0, 1.0])).min()) + 0.001
    with PushTwin(ground, shape, PhysicsConfig(), ArmConfig()) as twin:
        twin.place_rock(normal * lift, matrix_to_quaternion(rotation))
        assert twin.settle().settled
        start, _ = twin.rock_pose()
        # The arm is parked far away; 5 s of physics with the rock left alone.
        twin.place_arm(PushFrame(origin_m=np.array([0.0, 0.0, 50.0]), rotation=np.eye(3)))
        twin.push(np.zeros((5000, 3)), record_every=100)
        end, _ = twin.rock_pose()
    assert np.linalg.norm(end - start) < 0.0015
