"""Replaying simulated pushes against their own ground truth reproduces them; bad runs say why."""

from __future__ import annotations

import dataclasses

import numpy as np
from replaycases import experiment, truth_case

from workbench.replay import NOMINAL_PHYSICS, CloudView, ReplayCase, ReplayParams, replay_case


def test_a_truth_twin_reproduces_a_held_push_to_the_noise() -> None:
    result = experiment(6)  # flat, 37.75 kg: held at the arm's 20 N cap
    out = replay_case(truth_case(result), ReplayParams())
    assert out.status == "ok"
    assert out.comparison is not None
    assert out.comparison.nrmse_50ms < 0.03
    assert out.moved_sim is False
    assert out.moved_log is False


def test_a_truth_twin_reproduces_a_sliding_push_and_its_lag() -> None:
    result = experiment(10, mu=0.45, seed=2)  # flat, 0.78 kg: slides without tumbling
    out = replay_case(truth_case(result), ReplayParams().with_values({"physics.mu_static": 0.45}))
    assert out.comparison is not None
    assert out.comparison.nrmse_50ms < 0.03
    assert out.moved_sim is True
    assert out.moved_log is True
    # Wrench stamps run 3 ms ahead of the poses; the first pose is 2 ms into the push: 1 ms.
    assert abs(out.comparison.lag_s - 0.001) <= 0.002


def test_replays_are_deterministic() -> None:
    case = truth_case(experiment(9))
    a, b = replay_case(case, ReplayParams()), replay_case(case, ReplayParams())
    assert a.comparison is not None
    assert b.comparison is not None
    np.testing.assert_array_equal(a.comparison.f_sim_n, b.comparison.f_sim_n)


def test_without_poses_the_predetermined_push_is_replayed() -> None:
    out = replay_case(truth_case(experiment(6), with_poses=False), ReplayParams())
    assert out.status == "ok"
    assert out.command_source == "predetermined"
    assert out.moved_sim is False


def test_a_truth_run_without_its_terrain_is_reported_not_raised() -> None:
    case = dataclasses.replace(truth_case(experiment(6)), terrain=None)
    out = replay_case(case, ReplayParams())
    assert out.status == "failed"
    assert "terrain" in out.message


def test_a_run_without_wrench_samples_is_reported_not_raised() -> None:
    case = truth_case(experiment(6))
    empty = dataclasses.replace(case.log, wrench_ns=np.zeros(0, dtype=np.int64), force_n=np.zeros((0, 3)))
    out = replay_case(dataclasses.replace(case, log=empty), ReplayParams())
    assert out.status == "no_wrench"
    assert "wrench" in out.message


def test_a_cloud_run_without_a_target_obstacle_is_reported() -> None:
    log = truth_case(experiment(6)).log
    cloud = CloudView(points_m=np.zeros((0, 3)), labels=np.zeros(0, dtype=np.int32), target=None)
    out = replay_case(ReplayCase("r", "cloud", log, cloud=cloud), ReplayParams())
    assert out.status == "no_target"
    assert "target" in out.message


def _box_cloud() -> CloudView:
    rng = np.random.default_rng(0)
    g = rng.uniform(-0.8, 0.8, size=(3000, 2)) + np.array([1.0, 0.0])
    ground = np.column_stack([g, np.zeros(len(g))])
    # the visible faces of a 20 cm box standing on the ground
    u = rng.uniform(-0.1, 0.1, size=(800, 2))
    front = np.column_stack([np.full(400, 0.9), u[:400, 0], u[:400, 1] + 0.1])
    top = np.column_stack([u[400:, 0] + 1.0, u[400:, 1], np.full(400, 0.2)])
    pts = np.vstack([ground, front, top])
    labels = np.r_[np.full(len(ground), -1), np.zeros(800)].astype(np.int32)
    return CloudView(points_m=pts, labels=labels, target=0, rock_label="rock3")


def test_a_cloud_twin_that_does_not_settle_is_reported() -> None:
    log = truth_case(experiment(6)).log
    params = ReplayParams(physics=dataclasses.replace(NOMINAL_PHYSICS, settle_timeout_s=0.005))
    out = replay_case(ReplayCase("r", "cloud", log, cloud=_box_cloud()), params)
    assert out.status == "unsettled"
    assert "rest" in out.message


def test_a_labelled_cloud_rock_takes_the_label_mass() -> None:
    log = truth_case(experiment(6)).log
    out = replay_case(ReplayCase("r", "cloud", log, cloud=_box_cloud()), ReplayParams())
    assert out.mass_source == "label"
    assert out.mass_kg == 1.2
