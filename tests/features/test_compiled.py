"""The compiled (numba) kernels give the answers of the numpy code they replaced (numpy_reference.py).

Voxel grids, crops, ground labels, DBSCAN clusters and height refinements are identical; normals
and frame features agree within float rounding (only the neighbourhood sums of the normals add in
another order). The same holds in forked frame workers, whether or not the parent loaded the
kernels before forking.
"""

from __future__ import annotations

import dataclasses
import functools
import multiprocessing
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import numpy_reference as ref
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scenes import FULL_CAMERA, TEST_CAMERA, Rock, Scene, make_scene

from workbench.core import FeatureError
from workbench.features import (
    PROFILES,
    FeatureConfig,
    FrameFeatures,
    _compiled,
    cluster_obstacles,
    compute_frame_features,
    crop_points,
    estimate_normals,
    load_compiled_kernels,
    refine_by_height,
    robust_plane_normal,
    segment_ground,
    smallest_eigenvectors,
    voxel_downsample,
)
from workbench.features.pointcloud import _sparse_voxels


@functools.cache
def _scene(kind: str, slope_deg: float, full: bool = False, seed: int = 0) -> Scene:
    rocks = [Rock(kind, 2.0, 0.1, (0.4, 0.3, 0.25), yaw_deg=25.0, seed=seed),
             Rock("box", 1.4, -0.6, (0.2, 0.2, 0.15), yaw_deg=10.0),
             Rock("ellipsoid", 2.8, 0.7, (0.5, 0.4, 0.3))]
    return make_scene(rocks, slope_deg=slope_deg, camera=FULL_CAMERA if full else TEST_CAMERA, seed=seed,
                      bump_m=0.01)


SCENES = [("hull", 0.0), ("box", 12.0), ("ellipsoid", -8.0), ("hull", 18.0)]


def _cropped(scene: Scene) -> np.ndarray:
    pts = scene.xyz.astype(np.float64)
    return pts[ref.crop_points(pts, (0.0, 4.0), (-2.5, 2.5), (-2.0, 2.0))]


def _random_clouds() -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    blobs = np.vstack([rng.normal(c, 0.05, (200, 3)) for c in ([1, 0, 0], [1.3, 0.2, 0], [3, -1, 0.5])])
    return [rng.uniform(-3, 3, (2000, 3)), rng.normal(0, 0.3, (5000, 3)), blobs,
            np.repeat(rng.uniform(0, 1, (50, 3)), 4, axis=0), rng.uniform(0, 1, (1, 3)),
            rng.uniform(0, 1, (300, 3)).round(2)]  # points on cell faces


def test_crop_keeps_exactly_the_points_numpy_keeps() -> None:
    rng = np.random.default_rng(0)
    pts = rng.uniform(-5, 5, (5000, 3))
    pts[::7, 1] = np.nan
    pts[::11, 2] = np.inf
    pts[::13] = [4.0, 2.5, -2.0]  # on the closed box's faces
    box = ((0.0, 4.0), (-2.5, 2.5), (-2.0, 2.0))
    np.testing.assert_array_equal(crop_points(pts, *box), ref.crop_points(pts, *box))
    np.testing.assert_array_equal(crop_points(pts.astype(np.float32), *box),
                                  ref.crop_points(pts.astype(np.float32), *box))


@pytest.mark.parametrize("table", ["dense", "hashed"])
def test_voxel_grids_are_identical_to_numpys(table: str, monkeypatch: pytest.MonkeyPatch) -> None:
    if table == "hashed":
        monkeypatch.setattr(_compiled, "dense_cells", lambda n_points: 0)
    clouds = [*_random_clouds(), _cropped(_scene("hull", 8.0))]
    for pts in clouds:
        for voxel_m in (0.01, 0.03, 0.05, 0.5):
            got, want = voxel_downsample(pts, voxel_m), ref.voxel_downsample(pts, voxel_m)
            for name in ("centroids", "counts", "ijk", "inverse"):
                np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)


def test_voxels_beyond_int64_keys_are_found_by_sorting_with_the_same_answer() -> None:
    pts = _random_clouds()[1]
    grid = voxel_downsample(pts, 0.05)
    for got, want in zip(_sparse_voxels(pts, 0.05), (grid.centroids, grid.counts, grid.ijk, grid.inverse),
                         strict=True):
        np.testing.assert_array_equal(got, want)
    spread = np.array([[0.0, 0.0, 0.0], [1e4, -1e4, 3e3], [1e4, -1e4, 3e3], [-5e3, 2e3, 1.0]])
    tiny = voxel_downsample(spread, 1e-7)  # 1e11 cells a side: no flat int64 key
    assert tiny.counts.tolist() == [1, 1, 2]
    np.testing.assert_array_equal(tiny.centroids, spread[[3, 0, 1]])
    with pytest.raises(FeatureError, match="too far out"):
        voxel_downsample(np.array([[0.0, 0.0, 0.0], [1e300, 0.0, 0.0]]), 0.05)


def _assert_same_normals(got: np.ndarray, want: np.ndarray) -> None:
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)


@pytest.mark.parametrize("table", ["dense", "hashed"])
def test_grid_normals_match_numpys_within_rounding(table: str, monkeypatch: pytest.MonkeyPatch) -> None:
    if table == "hashed":
        monkeypatch.setattr(_compiled, "dense_cells", lambda n_points: 0)
    used = _cropped(_scene("box", 12.0))
    voxels = voxel_downsample(used, 0.03).centroids  # one point per cell, in key order
    cases = [(voxels, 0.03, 30, 0.2), (used, 0.03, 30, 0.2), (used[::3], 0.05, 9, 0.2),
             (voxels, 0.03, 30, 0.06),
             *((pts, 0.1, 30, 0.5) for pts in _random_clouds())]
    for pts, cell_m, k, radius_m in cases:
        for orient in ("up", "sensor"):
            kw = {"k": k, "radius_m": radius_m, "cell_m": cell_m, "orient": orient,
                  "sensor_origin": (0.3, 0.0, 0.05)}
            _assert_same_normals(estimate_normals(pts, **kw), ref.estimate_normals(pts, **kw))


def test_knn_normals_match_numpys() -> None:
    pts = voxel_downsample(_cropped(_scene("hull", 0.0)), 0.05).centroids
    _assert_same_normals(estimate_normals(pts, method="knn"), ref.estimate_normals(pts, method="knn"))


def test_closed_form_eigenvectors_match_numpys_including_degenerate_and_non_finite_matrices() -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(size=(400, 3, 3))
    spd = a @ a.transpose(0, 2, 1)
    plane = rng.normal(size=(100, 3, 2))
    planes = plane @ plane.transpose(0, 2, 1)  # rank 2: a unique normal
    line = rng.normal(size=(100, 3, 1))
    lines = line @ line.transpose(0, 2, 1)  # rank 1: none
    special = np.stack([np.zeros((3, 3)), np.eye(3), np.diag([1.0, 1.0, 1e-9]), np.full((3, 3), np.nan),
                        np.diag([np.inf, 1.0, 1.0]), np.diag([1e-30, 2e-30, 3e-30]),
                        np.diag([1e30, 2e30, 0.0])])
    cov = np.concatenate([spd, planes, lines, special, spd * 1e-12])
    with np.errstate(invalid="ignore"):  # the numpy code divides the NaN matrix
        want = ref.smallest_eigenvectors(cov)
    _assert_same_normals(smallest_eigenvectors(cov), want)
    with pytest.raises(FeatureError, match=r"\(M, 3, 3\)"):
        smallest_eigenvectors(np.zeros((4, 3)))


def test_ground_segmentation_matches_numpys() -> None:
    pts = voxel_downsample(_cropped(_scene("ellipsoid", -8.0)), 0.03).centroids
    normals = ref.estimate_normals(pts)
    normals[::50] = np.nan
    for threshold in (0.5, 0.85, 0.99):
        got, want = segment_ground(normals, threshold), ref.segment_ground(normals, threshold)
        np.testing.assert_array_equal(got.is_ground, want.is_ground)
        np.testing.assert_array_equal(got.ground_normal, want.ground_normal)
    nothing = np.full((4, 3), np.nan)
    np.testing.assert_array_equal(segment_ground(nothing).ground_normal,
                                  ref.segment_ground(nothing).ground_normal)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 400), eps_m=st.sampled_from([0.05, 0.15, 0.5]),
       min_points=st.integers(1, 12), spread=st.sampled_from([0.2, 1.0, 3.0]))
def test_dbscan_gives_scikit_learns_labels(seed: int, n: int, eps_m: float, min_points: int,
                                           spread: float) -> None:
    from sklearn.cluster import DBSCAN

    rng = np.random.default_rng(seed)
    centres = rng.uniform(-spread, spread, (4, 3))
    pts = centres[rng.integers(0, 4, n)] + rng.normal(0, spread / 8, (n, 3))
    pts[: n // 10] = pts[: n // 10].round(1)  # duplicates and points on cell faces
    raw = _compiled.dbscan_labels(pts, eps_m, min_points, _compiled.dense_cells(n))
    np.testing.assert_array_equal(raw, DBSCAN(eps=eps_m, min_samples=min_points,
                                              algorithm="ball_tree").fit_predict(pts))
    is_ground = rng.uniform(size=n) < 0.3
    np.testing.assert_array_equal(cluster_obstacles(pts, is_ground, eps_m=eps_m, min_points=min_points),
                                  ref.cluster_obstacles(pts, is_ground, eps_m=eps_m, min_points=min_points))


def test_border_points_join_the_cluster_scikit_learn_expands_first() -> None:
    # two dense groups whose eps-balls share one border point (index 0, not core itself)
    left = np.array([[-0.4, 0, 0], [-0.45, 0, 0], [-0.5, 0, 0], [-0.55, 0, 0]])
    right = -left
    pts = np.vstack([[[0.0, 0.0, 0.0]], right, left])
    labels = cluster_obstacles(pts, np.zeros(len(pts), bool), eps_m=0.41, min_points=4)
    np.testing.assert_array_equal(labels, ref.cluster_obstacles(pts, np.zeros(len(pts), bool), eps_m=0.41,
                                                                min_points=4))
    assert labels[0] == labels[1] != labels[-1]


@pytest.mark.parametrize(("kind", "slope_deg"), SCENES)
def test_height_refinement_matches_numpys(kind: str, slope_deg: float) -> None:
    used = _cropped(_scene(kind, slope_deg))
    grid = ref.voxel_downsample(used, 0.03)
    normals = ref.estimate_normals(grid.centroids)
    seg = ref.segment_ground(normals)
    labels = ref.cluster_obstacles(grid.centroids, seg.is_ground)[grid.inverse]
    assert labels.max() >= 1, "the scene has clusters to refine"
    for height_m in (0.005, 0.03):
        kw = {"height_m": height_m, "ring_m": 0.3, "margin_m": 0.03, "ground_normal": seg.ground_normal}
        np.testing.assert_array_equal(refine_by_height(used, labels, **kw),
                                      ref.refine_by_height(used, labels, **kw))


def _assert_same_features(got: FrameFeatures, want: FrameFeatures) -> None:
    np.testing.assert_array_equal(got.labels, want.labels)
    assert (got.n_points_in, got.n_points_used, got.n_voxels, got.n_rejected, got.target) == (
        want.n_points_in, want.n_points_used, want.n_voxels, want.n_rejected, want.target)
    np.testing.assert_allclose(got.ground_normal, want.ground_normal, rtol=0, atol=1e-12)
    assert len(got.obstacles) == len(want.obstacles)
    for a, b in zip(got.obstacles, want.obstacles, strict=True):
        for name, value in dataclasses.asdict(a).items():
            expected = getattr(b, name)
            if isinstance(value, float):
                assert value == pytest.approx(expected, rel=1e-9, abs=1e-12, nan_ok=True), name
            else:
                assert value == expected, name


CONFIGS = {
    "paper": FeatureConfig(),
    "study-code": PROFILES["study-code"],
    "sensor-mean-no-refine": dataclasses.replace(
        FeatureConfig(), normals=dataclasses.replace(FeatureConfig().normals, orient="sensor"),
        ground=dataclasses.replace(FeatureConfig().ground, refine=False),
        surface=dataclasses.replace(FeatureConfig().surface, normal="mean")),
    "no-voxels": dataclasses.replace(FeatureConfig(), voxel_m=0.0),
}


@pytest.mark.parametrize("config", list(CONFIGS))
@pytest.mark.parametrize(("kind", "slope_deg"), SCENES)
def test_frame_features_match_numpys(config: str, kind: str, slope_deg: float) -> None:
    scene = _scene(kind, slope_deg)
    cfg = CONFIGS[config]
    got = compute_frame_features(scene.xyz, cfg, sensor_origin=scene.sensor_origin)
    want = ref.compute_frame_features(scene.xyz, cfg, sensor_origin=scene.sensor_origin)
    assert len(want.obstacles) >= 1
    _assert_same_features(got, want)


def test_features_of_the_benchmarks_100k_point_frames_match_numpys() -> None:
    for seed in (0, 1):
        scene = _scene("hull", 6.0 - 12.0 * seed, full=True, seed=seed)
        _assert_same_features(compute_frame_features(scene.xyz), ref.compute_frame_features(scene.xyz))


def _features_of(xyz: np.ndarray) -> FrameFeatures:
    return compute_frame_features(xyz)


def test_forked_workers_give_the_parents_features() -> None:
    load_compiled_kernels()
    load_compiled_kernels()  # a second call loads nothing new
    frames = [_scene(kind, slope).xyz for kind, slope in SCENES[:2]]
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("fork")) as pool:
        forked = list(pool.map(_features_of, frames))
    for xyz, got in zip(frames, forked, strict=True):
        _assert_same_features(got, compute_frame_features(xyz))


_FORK_FIRST = """
import multiprocessing, pickle, sys
from concurrent.futures import ProcessPoolExecutor
import numpy as np
from workbench.features import compute_frame_features

def labels(xyz):
    f = compute_frame_features(xyz)
    return f.labels, [o.volume_m3 for o in f.obstacles]

if __name__ == "__main__":
    xyz = np.load(sys.argv[1])
    assert "numba" not in sys.modules
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("fork")) as pool:
        out = list(pool.map(labels, [xyz, xyz[::-1].copy()]))
    assert "numba" not in sys.modules  # only the workers loaded the kernels
    sys.stdout.buffer.write(pickle.dumps(out))
"""


def test_workers_forked_before_the_kernels_load_them_themselves(tmp_path: Path) -> None:
    import pickle

    xyz = _scene("box", 12.0).xyz
    np.save(tmp_path / "xyz.npy", xyz)
    script = tmp_path / "fork_first.py"
    script.write_text(_FORK_FIRST)
    out = subprocess.run([sys.executable, str(script), str(tmp_path / "xyz.npy")], capture_output=True,
                         check=True, timeout=300)
    (lab, vol), (lab_rev, vol_rev) = pickle.loads(out.stdout)
    want = compute_frame_features(xyz)
    np.testing.assert_array_equal(lab, want.labels)
    np.testing.assert_array_equal(lab_rev, want.labels[::-1])
    assert vol == pytest.approx([o.volume_m3 for o in want.obstacles], rel=1e-9)
    assert vol_rev == pytest.approx(vol, rel=1e-9)


def test_importing_the_package_does_not_import_numba() -> None:
    code = "import sys, workbench.features\nprint('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def _surfaces() -> list[np.ndarray]:
    rng = np.random.default_rng(11)
    out = []
    for n in (3, 4, 10, 60, 400, 3000):
        ab = rng.uniform(-0.3, 0.3, (n, 2))
        plane = np.column_stack([ab, 0.2 * ab[:, 0] - 0.1 * ab[:, 1] + rng.normal(0, 0.003, n)])
        rocks = rng.uniform(size=n) < 0.15  # pebbles and rock tops above the ground
        plane[rocks, 2] += rng.uniform(0.02, 0.1, rocks.sum())
        out.append(plane + np.array([2.0, 0.5, -0.35]))
    line = np.column_stack([np.linspace(0, 1, 50), np.zeros(50), np.zeros(50)])
    strip = np.column_stack([np.linspace(0, 1, 200), rng.normal(0, 0.002, 200), rng.normal(0, 0.001, 200)])
    same = np.tile([[1.0, 2.0, 0.0]], (20, 1))
    ties = np.repeat(out[3], 3, axis=0)  # every residual three times
    return [*out, line, strip, same, ties]


def test_the_robust_surface_plane_matches_numpys() -> None:
    for pts in _surfaces():
        for kw in ({}, {"min_points": 100, "min_spread_m": 0.02},
                   {"keep": 0.5, "steps": 1, "inlier_m": 0.005}, {"steps": 0}):
            got, want = robust_plane_normal(pts, **kw), ref.robust_plane_normal(pts, **kw)
            _assert_same_normals(got, want)


def test_the_local_ground_plane_of_a_ring_matches_numpys() -> None:
    from workbench.features.clusters import _ring_plane

    up = np.array([0.1, -0.05, 1.0]) / np.linalg.norm([0.1, -0.05, 1.0])
    for pts in _surfaces():
        x, y, z = (np.ascontiguousarray(pts[:, a]) for a in range(3))
        got, want = _ring_plane(x, y, z, up), ref._ring_plane(x, y, z, up)
        assert (got is None) == (want is None)
        if got is not None and want is not None:
            np.testing.assert_allclose(got[0], want[0], rtol=1e-9, atol=1e-12)
            assert got[1] == pytest.approx(want[1], rel=1e-9, abs=1e-15)
