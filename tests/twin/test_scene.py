"""The twin's scene: ray casting against a height field (MuJoCo's row-order trap), planes, the
MJCF template; its quaternions in and out are (x, y, z, w)."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.decode import matrix_to_quaternion, quaternion_to_matrix
from workbench.sim import TerrainConfig, generate_height_map
from workbench.twin import (
    ArmConfig,
    HeightFieldGround,
    HeightMap,
    PhysicsConfig,
    PlaneGround,
    PushTwin,
    box_rock,
    build_model,
    template_path,
)


def vertical_ray_heights(hmap: HeightMap, xy: np.ndarray) -> np.ndarray:
    """Ground heights under ``xy`` (n, 2) as the twin's rays see them (rock parked far away)."""
    with PushTwin(HeightFieldGround(hmap), box_rock("b", (0.05, 0.05, 0.05), 1.0), PhysicsConfig(),
                  ArmConfig()) as twin:
        twin.place_rock((0.0, 0.0, 100.0), (0.0, 0.0, 0.0, 1.0))
        out = []
        for x, y in xy:
            dist, _, _ = twin.cast_rays((x, y, 10.0), np.array([[0.0, 0.0, -1.0]]), cutoff_m=50.0)
            out.append(10.0 - dist[0])
    return np.asarray(out)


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


def test_a_plane_ground_tilts_the_model_geom_to_its_normal() -> None:
    ground = PlaneGround.inclined(np.radians(20.0), np.radians(30.0))
    model = build_model(ground, box_rock("b", (0.05, 0.05, 0.05), 1.0), PhysicsConfig(), ArmConfig())
    geom = next(i for i in range(model.ngeom) if model.geom(i).name == "ground")
    w, x, y, z = model.geom_quat[geom]
    assert quaternion_to_matrix((x, y, z, w))[:, 2] == pytest.approx(ground.normal, abs=1e-9)
    assert template_path().is_file()


def test_the_twin_takes_and_gives_quaternions_as_x_y_z_w() -> None:
    rotation = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 degrees about z
    quat = matrix_to_quaternion(rotation)
    assert quat == pytest.approx([0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)])
    rock = box_rock("b", (0.1, 0.05, 0.02), 1.0)
    with PushTwin(PlaneGround(), rock, PhysicsConfig(), ArmConfig()) as twin:
        twin.place_rock((0.0, 0.0, 1.0), quat)
        _, back = twin.rock_pose()
        assert back == pytest.approx(quat)
        extent = np.ptp(twin.rock_vertices_world(), axis=0)
        assert extent == pytest.approx([0.1, 0.2, 0.04])  # the long side now along y
