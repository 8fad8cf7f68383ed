"""One simulated experiment: ground truth, sensor noise and bias, clouds and frames."""

from __future__ import annotations

import re
from collections import Counter

import numpy as np
import pytest

from workbench.core import SimError
from workbench.decode import quaternion_to_matrix
from workbench.sim import (
    FRAME_BASE,
    FRAME_CAMERA,
    FRAME_FT,
    FRAME_ODOM,
    CampaignConfig,
    ExperimentResult,
    SimConfig,
    campaign_height_map,
    classify_slope,
    depth_sigma_m,
    plan_run,
    truth_height_map,
)


def test_the_truth_has_the_documented_keys_and_agrees_with_itself(experiment: ExperimentResult,
                                                                  sim_config: SimConfig,
                                                                  sim_seed: int) -> None:
    truth = experiment.truth
    for key in ("rock", "mass_kg", "mu", "slope_rad", "terrain", "force_limit_n", "moved", "displacement_m",
                "seed"):
        assert key in truth
    assert truth["rock"] == "rock4"
    assert truth["mass_kg"] == 0.78
    assert truth["force_limit_n"] == 20.0
    assert truth["seed"] == sim_seed
    assert truth["terrain"] == classify_slope(truth["slope_rad"], sim_config.campaign.terrain_threshold_rad)
    assert truth["terrain"] == truth["terrain_requested"] == "uphill"
    assert truth["slope_rad"] > sim_config.campaign.terrain_threshold_rad
    assert truth["moved"] == (truth["displacement_m"] > sim_config.arm.moved_threshold_m)
    assert truth["moved"]
    assert truth["moved_coulomb"]
    assert re.fullmatch(r"sim_(uphill|flat|downhill)_rock\d_run\d{3}", experiment.name)
    assert experiment.name == f"sim_{truth['terrain']}_{truth['rock']}_run004"


def test_the_force_signal_has_the_configured_bias_noise_rate_and_clock_offset(
        experiment: ExperimentResult, sim_config: SimConfig) -> None:
    ft = sim_config.ft
    w = experiment.wrench
    error_f = w.force_n - w.force_clean_n
    error_t = w.torque_nm - w.torque_clean_nm
    assert error_f.mean(axis=0) == pytest.approx(ft.bias_force_n, rel=0.1)
    assert error_t.mean(axis=0) == pytest.approx(ft.bias_torque_nm, rel=0.1)
    assert error_f.std(axis=0) == pytest.approx([ft.noise_force_n] * 3, rel=0.1)
    assert error_t.std(axis=0) == pytest.approx([ft.noise_torque_nm] * 3, rel=0.1)
    assert set(np.diff(w.log_time_ns).tolist()) == {round(1e9 / ft.rate_hz)}
    assert np.all(w.stamp_ns - w.log_time_ns == ft.clock_offset_ns)
    assert w.log_time_ns[0] == experiment.start_ns
    assert w.frame_id == FRAME_FT


def test_the_push_shows_in_the_force_and_moves_the_rock(experiment: ExperimentResult) -> None:
    w = experiment.wrench
    push_start = experiment.truth["times_ns"]["push_start"]
    before = w.force_clean_n[w.log_time_ns < push_start, 0]
    assert np.ptp(before) < 1e-9  # the stowed tool reads only its weight
    assert experiment.truth["peak_push_force_n"] > 2.0
    start = np.asarray(experiment.truth["rock_position_m"])
    end = np.asarray(experiment.truth["rock_final_position_m"])
    axis = np.asarray(experiment.truth["push_axis"])
    assert float((end - start) @ axis) > 0.05


def test_cloud_depth_noise_grows_with_range_as_configured(experiment: ExperimentResult,
                                                          sim_config: SimConfig) -> None:
    z_clean = np.concatenate([c.depth_clean_m.ravel() for c in experiment.clouds]).astype(np.float64)
    z = np.concatenate([c.xyz_m[..., 2].ravel() for c in experiment.clouds]).astype(np.float64)
    ok = np.isfinite(z_clean)
    normalised = (z[ok] - z_clean[ok]) / depth_sigma_m(z_clean[ok], sim_config.camera)
    assert float(normalised.std()) == pytest.approx(1.0, rel=0.1)
    assert abs(float(normalised.mean())) < 0.05
    assert depth_sigma_m(1.0, sim_config.camera) == pytest.approx(0.0025)
    assert depth_sigma_m(4.0, sim_config.camera) == pytest.approx(0.040)


def test_clouds_are_organised_and_recorded_during_the_approach(experiment: ExperimentResult,
                                                               sim_config: SimConfig) -> None:
    cam = sim_config.camera
    stamps = np.array([c.stamp_ns for c in experiment.clouds])
    assert len(stamps) >= 10
    assert set(np.diff(stamps).tolist()) == {round(1e9 / cam.rate_hz)}
    assert stamps[-1] <= experiment.truth["times_ns"]["approach_end"]
    for cloud in experiment.clouds:
        assert cloud.xyz_m.shape == (cam.height, cam.width, 3)
        assert cloud.rgb.shape == (cam.height, cam.width, 3)
    assert experiment.cloud_frame_id == FRAME_CAMERA


def _pose(transforms: list, parent: str, child: str, stamp: int) -> tuple[np.ndarray, np.ndarray]:
    tr = next(t for t in transforms
              if t.parent_frame == parent and t.child_frame == child and t.stamp_ns == stamp)
    return quaternion_to_matrix(tr.rotation_xyzw), np.asarray(tr.translation_m)


def test_clouds_through_tf_land_on_the_height_map_within_1_mm(experiment: ExperimentResult,
                                                              sim_config: SimConfig, sim_seed: int) -> None:
    hmap = campaign_height_map(sim_config.terrain, sim_seed)
    r_bc, t_bc = _pose(list(experiment.tf_static), FRAME_BASE, FRAME_CAMERA, experiment.start_ns)
    cloud = experiment.clouds[3]
    r_ob, t_ob = _pose(list(experiment.tf), FRAME_ODOM, FRAME_BASE, cloud.stamp_ns)
    rays = cloud.xyz_m.reshape(-1, 3).astype(np.float64)
    depth = cloud.depth_clean_m.ravel().astype(np.float64)
    ok = np.isfinite(depth)
    clean = rays[ok] / rays[ok, 2:3] * depth[ok, None]  # the noise-free point on each pixel's ray
    world = (clean @ r_bc.T + t_bc) @ r_ob.T + t_ob
    above = world[:, 2] - hmap.height_at(world[:, 0], world[:, 1])
    on_ground = np.abs(above) < 0.001
    assert on_ground.mean() > 0.9
    assert np.all(above[~on_ground] > 0)  # the rest is the rock


def test_the_base_is_gravity_aligned_and_faces_the_push(experiment: ExperimentResult) -> None:
    base = [t for t in experiment.tf if t.child_frame == FRAME_BASE]
    heading = experiment.truth["push_heading_rad"]
    for t in base:
        rot = quaternion_to_matrix(t.rotation_xyzw)
        assert rot[:, 2] == pytest.approx([0.0, 0.0, 1.0], abs=1e-9)
        assert rot[:, 0] == pytest.approx([np.cos(heading), np.sin(heading), 0.0], abs=1e-9)
    # the end effector moves along the push axis during the push
    ee = experiment.ee_poses
    moved = np.asarray(ee[-1].position_m) - np.asarray(ee[0].position_m)
    r_ob, _ = _pose(list(experiment.tf), FRAME_ODOM, FRAME_BASE, base[-1].stamp_ns)
    along = float((r_ob @ moved) @ np.asarray(experiment.truth["push_axis"]))
    assert along > 0.1


def test_the_campaign_plan_balances_rocks_and_terrain_classes() -> None:
    cfg = SimConfig()
    plan = [plan_run(cfg, i) for i in range(90)]
    counts = Counter((rock.name, terrain) for rock, terrain in plan)
    assert len(counts) == 18
    assert set(counts.values()) == {5}
    no_flat = SimConfig(campaign=CampaignConfig(proportions=(1.0, 0.0, 1.0)))
    assert Counter(t for _, t in (plan_run(no_flat, i) for i in range(60))) == {"uphill": 30, "downhill": 30}


def test_the_truth_records_the_terrain_to_make_it_again(experiment: ExperimentResult, sim_config: SimConfig,
                                                        sim_seed: int) -> None:
    again = truth_height_map(experiment.truth)
    assert np.array_equal(again.heights_m, campaign_height_map(sim_config.terrain, sim_seed).heights_m)
    with pytest.raises(SimError, match="no terrain record"):
        truth_height_map({"name": "x", "terrain_map": {"seed": 0, "config": [1, 2]}})
