"""Terrain height maps, and ray casting against them (the row-order trap of MuJoCo height fields)."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.sim import (
    ArmConfig,
    HeightFieldGround,
    HeightMap,
    PhysicsConfig,
    PushTwin,
    TerrainConfig,
    box_rock,
    fit_ground_plane,
    generate_height_map,
)


def vertical_ray_heights(hmap: HeightMap, xy: np.ndarray) -> np.ndarray:
    """Ground heights under ``xy`` (n, 2) as the twin's rays see them (rock parked far away)."""
    with PushTwin(HeightFieldGround(hmap), box_rock("b", (0.05, 0.05, 0.05), 1.0), PhysicsConfig(),
                  ArmConfig()) as twin:
        twin.place_rock((0.0, 0.0, 100.0), (1.0, 0.0, 0.0, 0.0))
        out = []
        for x, y in xy:
            dist, _, _ = twin.cast_rays((x, y, 10.0), np.array([[0.0, 0.0, -1.0]]), cutoff_m=50.0)
            out.append(10.0 - dist[0])
    return np.asarray(out)


def test_the_height_map_is_deterministic_in_its_seed() -> None:
    cfg = TerrainConfig()
    a = generate_height_map(cfg, 4)
    assert np.array_equal(a.heights_m, generate_height_map(cfg, 4).heights_m)
    assert not np.array_equal(a.heights_m, generate_height_map(cfg, 5).heights_m)


def test_the_terrain_has_two_hills_and_two_pits_with_the_asked_sizes() -> None:
    cfg = TerrainConfig()
    hmap = generate_height_map(cfg, 0)
    hills = [f for f in hmap.features if f[3] > 0]
    pits = [f for f in hmap.features if f[3] < 0]
    assert len(hills) == 2
    assert len(pits) == 2
    assert all(0.30 <= f[3] <= 0.35 for f in hills)
    assert all(-0.25 <= f[3] <= -0.20 for f in pits)
    for x, y, _, amp in hmap.features:  # the map is high on hills, low in pits
        assert np.sign(hmap.height_at(x, y)) == np.sign(amp)
    slopes = hmap.slope_deg()
    assert 1.0 < float(np.median(slopes)) < 8.0
    assert 8.0 < float(slopes.max()) < 25.0


def test_ray_cast_heights_match_the_height_map_within_1_mm() -> None:
    hmap = generate_height_map(TerrainConfig(), 2)
    xy = np.random.default_rng(0).uniform(-4.9, 4.9, size=(300, 2))
    got = vertical_ray_heights(hmap, xy)
    assert np.max(np.abs(got - hmap.height_at(xy[:, 0], xy[:, 1]))) < 0.001


def test_rows_run_from_low_y_to_high_y_in_the_twin() -> None:
    # A ramp rising towards +y: the row-order trap would flip it.
    axis = np.linspace(-5.0, 5.0, 101)
    heights = np.tile(0.1 * axis[:, None], (1, 101))
    hmap = HeightMap(heights_m=heights, size_m=10.0, seed=0, features=())
    got = vertical_ray_heights(hmap, np.array([[0.01, 4.02], [0.01, -4.02], [3.03, 2.01]]))
    assert got == pytest.approx([0.402, -0.402, 0.201], abs=1e-3)


def test_the_ground_plane_fit_recovers_a_tilted_plane() -> None:
    axis = np.linspace(-5.0, 5.0, 201)
    xx, yy = np.meshgrid(axis, axis)
    hmap = HeightMap(heights_m=0.2 * xx - 0.1 * yy + 0.3, size_m=10.0, seed=0, features=())
    h0, grad = fit_ground_plane(hmap, 1.0, 2.0, 0.5)
    assert h0 == pytest.approx(0.2 - 0.2 + 0.3)
    assert grad == pytest.approx((0.2, -0.1))
