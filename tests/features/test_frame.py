"""compute_frame_features on synthetic stereo scenes with known answers: the issue's accuracy points.

Scenes come from ``scenes.py``: one camera on the robot's head 0.4 m above the ground, rocks 1 to
3 m away with their far side occluded, stereo depth noise growing with the square of the distance.
Most tests use ~43k-point frames (``TEST_CAMERA``) to stay fast; the slope test uses the issue's
100k-point frames.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scenes import FULL_CAMERA, TEST_CAMERA, Rock, Scene, make_scene, study_rocks
from scipy.spatial.transform import Rotation

from workbench.core import FeatureError
from workbench.features import (
    LABEL_GROUND,
    LABEL_OUTSIDE,
    PROFILES,
    FeatureConfig,
    FrameFeatures,
    ObstacleFeatures,
    compute_frame_features,
    rigid_transform,
)

KINDS = ("hull", "box", "ellipsoid")


def _features(scene: Scene, cfg: FeatureConfig | None = None) -> FrameFeatures:
    return compute_frame_features(scene.xyz, cfg, sensor_origin=scene.sensor_origin)


def _target(scene: Scene, cfg: FeatureConfig | None = None) -> ObstacleFeatures:
    found = [o for o in _features(scene, cfg).obstacles if o.is_target]
    assert found, "no target obstacle"
    return found[0]


def _rock_sizes(rng: np.random.Generator) -> tuple[float, float, float]:
    return (rng.uniform(0.15, 0.45), rng.uniform(0.15, 0.45), rng.uniform(0.12, 0.3))


# --- slope and theta -------------------------------------------------------------------------------

@pytest.mark.parametrize("slope_deg", [0, 5, 10, 15, 20, -5, -10, -15, -20])
def test_the_slope_under_the_target_is_within_one_degree_uphill_and_downhill(slope_deg: int) -> None:
    rng = np.random.default_rng(100 + slope_deg)
    for kind, x in zip(KINDS, (1.2, 2.0, 2.8), strict=True):
        rock = Rock(kind, x, rng.uniform(-0.2, 0.2), _rock_sizes(rng), yaw_deg=rng.uniform(0, 90))
        scene = make_scene([rock], slope_deg=slope_deg, camera=FULL_CAMERA, seed=slope_deg + 50)
        target = _target(scene)
        assert math.degrees(target.slope_rad) == pytest.approx(abs(slope_deg), abs=1.0), (kind, x)


@pytest.mark.parametrize("slope_deg", [-10, 10])
def test_small_rocks_far_away_still_get_the_slope_within_one_degree(slope_deg: int) -> None:
    # The three small study rocks 2.2 to 2.9 m away have a few dozen ground points around them, partly
    # the flat tops of pebble-like rocks: a plain plane through them was off by up to 17 degrees (37 %
    # of such frames beyond 1 degree); the default refits without outliers and grows the footprint.
    errors = []
    for seed in range(3):
        for x in (2.2, 2.9):
            for rock in study_rocks("hull", x_m=x, yaw_deg=15.0 * seed, seed=seed)[3:]:
                scene = make_scene([rock], slope_deg=slope_deg, camera=TEST_CAMERA, seed=seed)
                errors.append(math.degrees(_target(scene).theta_rad - math.pi / 2) - slope_deg)
    assert max(abs(e) for e in errors) < 1.0, errors


@pytest.mark.parametrize("seed", range(6))
def test_theta_is_larger_uphill_than_flat_than_downhill_and_flat_is_a_right_angle(seed: int) -> None:
    rng = np.random.default_rng(seed)
    rock = Rock(KINDS[seed % 3], rng.uniform(1.0, 3.0), rng.uniform(-0.3, 0.3), _rock_sizes(rng),
                yaw_deg=rng.uniform(0, 90), seed=seed)
    theta = {s: _target(make_scene([rock], slope_deg=s, camera=TEST_CAMERA, seed=seed)).theta_rad
             for s in (-12, -4, 0, 4, 12)}
    assert theta[12] > theta[4] > theta[0] > theta[-4] > theta[-12]
    assert math.degrees(theta[0]) == pytest.approx(90.0, abs=3.0)


def test_the_mean_of_normals_misses_the_slope_that_the_plane_fit_finds() -> None:
    paper = FeatureConfig()
    by_mean = dataclasses.replace(paper, surface=dataclasses.replace(paper.surface, normal="mean"))
    err_plane, err_mean = [], []
    for i, (kind, slope) in enumerate(zip(KINDS * 2, (15, -15, 10, -10, 5, 20), strict=True)):
        rock = Rock(kind, 1.2 + 0.3 * i, 0.1, (0.4, 0.3, 0.25), yaw_deg=20 + 10 * i, seed=i)
        scene = make_scene([rock], slope_deg=slope, camera=TEST_CAMERA, seed=i)
        err_plane.append(abs(math.degrees(_target(scene).slope_rad) - abs(slope)))
        err_mean.append(abs(math.degrees(_target(scene, by_mean).slope_rad) - abs(slope)))
    assert np.mean(err_plane) < 0.5
    assert np.mean(err_mean) > 1.5


# --- size and shape --------------------------------------------------------------------------------

def test_box_volumes_are_within_20_percent_of_the_visible_box() -> None:
    rng = np.random.default_rng(7)
    for i in range(16):
        size = (rng.uniform(0.25, 0.5), rng.uniform(0.25, 0.5), rng.uniform(0.15, 0.3))
        rock = Rock("box", rng.uniform(1.0, 2.5), rng.uniform(-0.2, 0.2), size, yaw_deg=rng.uniform(0, 90))
        scene = make_scene([rock], slope_deg=rng.uniform(-10, 10), camera=TEST_CAMERA, seed=i)
        assert _target(scene).volume_m3 == pytest.approx(scene.visible_volume_m3(0), rel=0.2), rock


def test_the_six_study_rock_sizes_rank_correctly_by_volume_in_95_percent_of_frames() -> None:
    rng = np.random.default_rng(21)
    n_frames, ranked = 20, 0
    for i in range(n_frames):
        x, y, yaw = rng.uniform(1.0, 3.0), rng.uniform(-0.2, 0.2), rng.uniform(0, 90)
        slope = rng.uniform(-15, 15)
        rocks = study_rocks(KINDS[i % 3], x_m=x, y_m=y, yaw_deg=yaw, seed=i)  # largest first
        scenes = [make_scene([r], slope_deg=slope, camera=TEST_CAMERA, seed=200 + 7 * i + j)
                  for j, r in enumerate(rocks)]
        volumes = [_target(scene).volume_m3 for scene in scenes]
        ranked += bool(np.all(np.diff(volumes) < 0))
    assert ranked >= 0.95 * n_frames


@pytest.mark.parametrize("seed", range(8))
def test_ellipsoids_score_lower_than_boxes_and_angular_rocks_of_the_same_size(seed: int) -> None:
    rng = np.random.default_rng(seed)
    size = (rng.uniform(0.3, 0.5), rng.uniform(0.3, 0.5), rng.uniform(0.2, 0.3))
    x, y, yaw = rng.uniform(1.0, 2.0), rng.uniform(-0.2, 0.2), rng.uniform(0, 90)
    score = {kind: _target(make_scene([Rock(kind, x, y, size, yaw_deg=yaw, seed=seed)],
                                      camera=TEST_CAMERA, seed=seed)).shape_score for kind in KINDS}
    assert score["ellipsoid"] < score["box"]
    assert score["ellipsoid"] < score["hull"]


# --- segmentation ----------------------------------------------------------------------------------

def _three_rock_scene(i: int, rng: np.random.Generator) -> Scene:
    """Three rocks more than eps = 0.5 m apart (closer ones merge, as DBSCAN with the paper's eps
    must) on a gentle height field (1 cm bumps over 3 m) at a random slope."""
    spots = ((1.4, -0.6), (2.0, 0.5), (2.8, -0.4))
    rocks = [Rock(KINDS[(j + i) % 3], x + rng.uniform(-0.1, 0.1), y + rng.uniform(-0.1, 0.1),
                  _rock_sizes(rng), yaw_deg=rng.uniform(0, 90), seed=j + i) for j, (x, y) in enumerate(spots)]
    return make_scene(rocks, slope_deg=rng.uniform(-15, 15), bump_m=0.01, bump_wavelength_m=3.0,
                      camera=TEST_CAMERA, seed=300 + i)


def test_rock_points_are_obstacles_and_ground_points_are_ground() -> None:
    rng = np.random.default_rng(5)
    rock_hits = rock_total = 0
    for i in range(8):
        scene = _three_rock_scene(i, rng)
        features = _features(scene)
        used = features.labels != LABEL_OUTSIDE
        assert len(features.obstacles) == 3
        ground = (scene.rock_index == -1) & used
        assert np.mean(features.labels[ground] >= 0) <= 0.02
        for j in range(3):
            rock = (scene.rock_index == j) & used
            ids, counts = np.unique(features.labels[rock], return_counts=True)
            best = max((n for k, n in zip(ids, counts, strict=True) if k >= 0), default=0)
            assert best >= 0.9 * rock.sum(), scene.rocks[j]
            rock_hits += best
            rock_total += int(rock.sum())
    assert rock_hits >= 0.95 * rock_total


def test_without_height_refinement_a_flat_rock_top_counts_as_ground() -> None:
    scene = make_scene([Rock("box", 1.5, 0.0, (0.45, 0.45, 0.2), yaw_deg=10)], camera=TEST_CAMERA)
    paper = FeatureConfig()
    as_written = dataclasses.replace(paper, ground=dataclasses.replace(paper.ground, refine=False))
    rock = scene.rock_index == 0
    with_refine = np.mean(_features(scene).labels[rock] == 0)
    without = np.mean(_features(scene, as_written).labels[rock] == 0)
    assert with_refine >= 0.95 > without


# --- labels, edge cases, profiles ------------------------------------------------------------------

def test_labels_name_each_point_s_obstacle_or_ground_or_outside() -> None:
    scene = make_scene([Rock("hull", 1.8, 0.2, (0.3, 0.3, 0.2), seed=1)], camera=TEST_CAMERA)
    xyz = np.vstack([scene.xyz, [[np.nan, 0, 0], [9.0, 0.0, 0.0]]]).astype(np.float32)
    features = compute_frame_features(xyz)
    assert features.labels.shape == (len(xyz),)
    assert features.labels[-2:].tolist() == [LABEL_OUTSIDE, LABEL_OUTSIDE]
    assert features.n_points_in == len(xyz)
    assert features.n_points_used == int(np.sum(features.labels != LABEL_OUTSIDE))
    for obstacle in features.obstacles:
        assert obstacle.n_points == int(np.sum(features.labels == obstacle.obstacle))
    assert features.target == 0
    assert features.obstacles[0].is_target
    assert features.obstacles[0].vpp_class in ("S", "P", "O")


def test_obstacles_are_numbered_nearest_first() -> None:
    rocks = [Rock("box", 2.6, 0.3, (0.3, 0.3, 0.2)), Rock("hull", 1.3, -0.4, (0.3, 0.3, 0.2), seed=2)]
    obstacles = _features(make_scene(rocks, camera=TEST_CAMERA)).obstacles
    assert [o.obstacle for o in obstacles] == [0, 1]
    assert obstacles[0].cx < 1.4 < 2.2 < obstacles[1].cx


def test_a_frame_without_rocks_or_points_has_no_obstacles() -> None:
    empty = compute_frame_features(np.zeros((0, 3), np.float32))
    assert empty.obstacles == ()
    assert empty.target is None
    assert empty.ground_normal == (0.0, 0.0, 1.0)
    flat = _features(make_scene([], slope_deg=5, camera=TEST_CAMERA))
    assert flat.obstacles == ()
    assert np.all(flat.labels[flat.labels != LABEL_OUTSIDE] == LABEL_GROUND)
    assert math.degrees(math.acos(flat.ground_normal[2])) == pytest.approx(5, abs=0.5)


def test_the_study_code_profile_runs_on_the_same_frames() -> None:
    scene = make_scene([Rock("box", 1.5, 0.0, (0.4, 0.4, 0.25), yaw_deg=30)], camera=TEST_CAMERA)
    target = _target(scene, PROFILES["study-code"])
    assert target.theta_rad == pytest.approx(math.pi / 2, abs=0.1)
    assert target.shape_rms > 0
    assert math.isfinite(target.g)


# --- invariance ------------------------------------------------------------------------------------

@functools.cache
def _invariance_scene() -> tuple[Scene, FrameFeatures]:
    rocks = [Rock("hull", 1.6, -0.4, (0.35, 0.3, 0.22), yaw_deg=25, seed=4),
             Rock("box", 2.4, 0.5, (0.3, 0.35, 0.2), yaw_deg=60)]
    scene = make_scene(rocks, slope_deg=6, bump_m=0.01, bump_wavelength_m=3.0, camera=TEST_CAMERA, seed=9)
    return scene, _features(scene)


def _assert_same_obstacles(a: FrameFeatures, b: FrameFeatures, fields: tuple[str, ...] | None = None,
                           rel: float = 1e-6) -> None:
    assert len(a.obstacles) == len(b.obstacles)
    for oa, ob in zip(a.obstacles, b.obstacles, strict=True):
        for name in fields or tuple(f.name for f in dataclasses.fields(oa)):
            va, vb = getattr(oa, name), getattr(ob, name)
            if isinstance(va, float):
                assert vb == pytest.approx(va, rel=rel, abs=1e-9), name
            else:
                assert vb == va, name


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_shuffling_the_points_changes_no_feature(seed: int) -> None:
    scene, expected = _invariance_scene()
    perm = np.random.default_rng(seed).permutation(len(scene.xyz))
    got = compute_frame_features(scene.xyz[perm], sensor_origin=scene.sensor_origin)
    _assert_same_obstacles(expected, got)
    np.testing.assert_array_equal(got.labels, expected.labels[perm])


@settings(max_examples=10, deadline=None)
@given(angles=st.tuples(*[st.floats(-math.pi, math.pi)] * 3), shift=st.tuples(*[st.floats(-5, 5)] * 3))
def test_a_rigid_motion_of_the_scene_undone_by_the_callers_transform_changes_no_feature(
        angles: tuple[float, float, float], shift: tuple[float, float, float]) -> None:
    scene, expected = _invariance_scene()
    to_sensor = np.eye(4)
    to_sensor[:3, :3] = Rotation.from_euler("xyz", angles).as_matrix()
    to_sensor[:3, 3] = shift
    in_sensor = rigid_transform(scene.xyz, to_sensor)  # float32, as a driver would deliver it
    got = compute_frame_features(rigid_transform(in_sensor, np.linalg.inv(to_sensor)))
    _assert_same_obstacles(expected, got, ("slope_rad", "volume_m3", "shape_score", "theta_rad"), rel=0.02)


def test_a_cloud_handed_over_with_its_transform_gives_the_features_of_the_transformed_cloud() -> None:
    scene, _ = _invariance_scene()
    to_sensor = np.eye(4)
    to_sensor[:3, :3] = Rotation.from_euler("xyz", (0.3, -1.2, 2.0)).as_matrix()
    to_sensor[:3, 3] = (0.3, -0.1, 0.5)
    in_sensor = rigid_transform(scene.xyz, to_sensor)  # float32, as a driver would deliver it
    to_robot = np.linalg.inv(to_sensor)
    moved = in_sensor.astype(np.float64) @ to_robot[:3, :3].T + to_robot[:3, 3]  # what callers did
    want = compute_frame_features(moved)
    for xyz in (in_sensor, in_sensor.astype(np.float64)):
        got = compute_frame_features(xyz, transform=to_robot)
        np.testing.assert_array_equal(got.labels, want.labels)
        assert len(got.obstacles) == len(want.obstacles) >= 1
        for a, b in zip(got.obstacles, want.obstacles, strict=True):
            for name, value in dataclasses.asdict(a).items():
                assert value == (pytest.approx(getattr(b, name), rel=1e-9, abs=1e-12)
                                 if isinstance(value, float) else getattr(b, name)), name
    same = compute_frame_features(scene.xyz, transform=np.eye(4))
    np.testing.assert_array_equal(same.labels, compute_frame_features(scene.xyz).labels)
    with pytest.raises(FeatureError, match="proper rotation"):
        compute_frame_features(scene.xyz, transform=np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(FeatureError, match=r"\(N, 3\)"):
        compute_frame_features(scene.xyz[:, :2], transform=np.eye(4))


@pytest.mark.parametrize("quarter_turns", [1, 2, 3])
def test_turning_the_whole_scene_about_a_rock_keeps_its_slope_and_volume(quarter_turns: int) -> None:
    scene, expected = _invariance_scene()
    rock = expected.obstacles[0]
    about = np.eye(4)
    about[:3, 3] = (rock.cx, rock.cy, 0.0)
    turn = np.eye(4)
    turn[:3, :3] = Rotation.from_euler("z", quarter_turns * math.pi / 2).as_matrix()
    moved = rigid_transform(scene.xyz, about @ turn @ np.linalg.inv(about))
    got = min(compute_frame_features(moved).obstacles,
              key=lambda o: math.hypot(o.cx - rock.cx, o.cy - rock.cy))
    assert math.degrees(got.slope_rad) == pytest.approx(math.degrees(rock.slope_rad), abs=0.3)
    assert got.volume_m3 == pytest.approx(rock.volume_m3, rel=0.03)


@pytest.mark.parametrize("change", [
    {"voxel_m": 0.0},
    {"normals": {"method": "knn"}},
    {"normals": {"orient": "sensor"}},
    {"surface": {"normal": "mean", "theta_reference": "displacement"}},
    {"vpp": {"shape_feature": "shape_rms"}},
])
def test_every_configuration_choice_finds_the_rock(change: dict[str, object]) -> None:
    paper = FeatureConfig()
    cfg = paper
    for key, value in change.items():
        cfg = dataclasses.replace(cfg, **{key: dataclasses.replace(getattr(paper, key), **value)
                                          if isinstance(value, dict) else value})
    scene = make_scene([Rock("hull", 1.6, 0.1, (0.35, 0.3, 0.2), yaw_deg=15, seed=2)], slope_deg=8,
                       camera=TEST_CAMERA, seed=1)
    target = _target(scene, cfg)
    assert target.volume_m3 == pytest.approx(scene.visible_volume_m3(0), rel=0.25)
    assert math.degrees(target.slope_rad) == pytest.approx(8, abs=3)
