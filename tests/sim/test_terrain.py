"""Terrain generation: deterministic height maps with the asked hills and pits, local plane fits."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.sim import TerrainConfig, fit_ground_plane, generate_height_map
from workbench.twin import HeightMap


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


def test_the_ground_plane_fit_recovers_a_tilted_plane() -> None:
    axis = np.linspace(-5.0, 5.0, 201)
    xx, yy = np.meshgrid(axis, axis)
    hmap = HeightMap(heights_m=0.2 * xx - 0.1 * yy + 0.3, size_m=10.0, seed=0, features=())
    h0, grad = fit_ground_plane(hmap, 1.0, 2.0, 0.5)
    assert h0 == pytest.approx(0.2 - 0.2 + 0.3)
    assert grad == pytest.approx((0.2, -0.1))
