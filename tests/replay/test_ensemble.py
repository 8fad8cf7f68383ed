"""An ensemble of twins sharing one compiled model gives the log's band, coverage, p_moved and CRPS."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest
from replaycases import experiment, truth_case

from workbench.replay import (
    EnsemblePriors,
    ReplayOutcome,
    ReplayParams,
    build_twin,
    crps,
    draw_members,
    member_rng,
    replay_case,
    replay_ensemble,
)
from workbench.twin import PushTwin

# Run 10 of the campaign at mu 0.45: a 0.78 kg rock on flat ground that slides (about 1 s per twin).
MU = 0.45
PARAMS = ReplayParams().with_values({"physics.mu_static": MU})


def _case():  # type: ignore[no-untyped-def]
    return truth_case(experiment(10, mu=MU, seed=2))


@functools.lru_cache(maxsize=4)
def _ensemble(k: int, seed: int) -> ReplayOutcome:
    return replay_ensemble(_case(), PARAMS, k, seed=seed)


def test_the_crps_of_an_empirical_distribution_matches_a_hand_computed_example() -> None:
    # E|X - 3| = (2 + 1 + 1) / 3; E|X - X'| over the 9 ordered pairs = 2 (1 + 3 + 2) / 9
    assert crps([1.0, 2.0, 4.0], 3.0) == pytest.approx(4 / 3 - 0.5 * 12 / 9)
    assert crps([2.5], 1.0) == pytest.approx(1.5)  # one member: the absolute error
    assert crps([3.0, 3.0, 3.0], 3.0) == 0.0
    assert np.isnan(crps([], 1.0))


def test_an_ensemble_gives_the_distribution_level_metrics() -> None:
    out = _ensemble(4, 0)
    assert out.status == "ok", out.message
    e = out.ensemble
    assert e is not None
    assert (e.k, e.k_drawn, e.seed) == (4, 4, 0)
    assert 0.0 <= e.band_coverage <= 1.0
    assert e.band_width_n > 0
    assert e.p_moved == 1.0  # the rock slides in every twin, as in the log
    assert e.peak_crps_n >= 0
    assert e.plateau_crps_n >= 0
    assert np.all(e.q05_n <= e.q50_n)
    assert np.all(e.q50_n <= e.q95_n)
    assert e.stamp_ns.size == e.q05_n.size > 1000
    # the single-twin keys are the median member's
    assert out.comparison is not None
    assert out.moved_sim is True
    assert out.mu == MU


def test_an_ensemble_is_deterministic_for_a_seed() -> None:
    a, b = _ensemble(4, 0), replay_ensemble(_case(), PARAMS, 4, seed=0)
    assert a.ensemble is not None
    assert b.ensemble is not None
    assert a.comparison is not None
    assert b.comparison is not None
    np.testing.assert_array_equal(a.ensemble.q95_n, b.ensemble.q95_n)
    np.testing.assert_array_equal(a.comparison.f_sim_n, b.comparison.f_sim_n)
    assert a.ensemble.band_coverage == b.ensemble.band_coverage


def test_members_come_from_the_run_and_the_seed_not_from_k() -> None:
    spec = build_twin(_case(), PARAMS)
    priors = EnsemblePriors()
    four = draw_members(spec, PARAMS, priors, 4, member_rng(0, "run"))
    again = draw_members(spec, PARAMS, priors, 4, member_rng(0, "run"))
    other = draw_members(spec, PARAMS, priors, 4, member_rng(1, "run"))
    assert [m.mu_static for m in four] == [m.mu_static for m in again]
    assert [m.mu_static for m in four] != [m.mu_static for m in other]
    mus = np.array([m.mu_static for m in draw_members(spec, PARAMS, priors, 400, member_rng(0, "run"))])
    assert np.median(mus) == pytest.approx(MU, rel=0.03)  # lognormal about the nominal value
    assert np.std(np.log(mus)) == pytest.approx(priors.mu_sigma, rel=0.15)
    # a truth twin starts within the solver's uncertainty of the simulator's pose
    assert max(float(np.linalg.norm(m.position_m - spec.position_m)) for m in four) < 1e-5


def test_an_ensemble_without_spread_is_the_single_twin_on_one_compiled_model() -> None:
    case = _case()
    none = EnsemblePriors(**{f.name: 0.0 for f in dataclasses.fields(EnsemblePriors)})
    out = replay_ensemble(case, PARAMS, 2, priors=none)
    single = replay_case(case, PARAMS)
    assert out.ensemble is not None
    assert out.comparison is not None
    assert single.comparison is not None
    # the second member ran on the model (and data) the first one used: reset, not recompiled
    np.testing.assert_array_equal(out.comparison.f_sim_n, single.comparison.f_sim_n)
    assert out.ensemble.peak_crps_n == pytest.approx(abs(single.comparison.peak_error_n), abs=1e-9)


def test_a_rock_mass_set_on_the_compiled_model_acts_as_a_compiled_one() -> None:
    case = _case()
    spec = build_twin(case, PARAMS)
    heavier = spec.rock.mass_kg * 1.3

    def push(twin: PushTwin) -> np.ndarray:
        from workbench.replay import command_from_poses

        log = case.log
        assert log.pose_ns is not None
        cmd = command_from_poses(log.pose_ns, log.pose_m, log.pose_quat_xyzw, spec.world_from_base,
                                 log.wrench_ns, log.force_n, PARAMS)
        twin.place_rock(spec.position_m, spec.quat_xyzw)
        twin.place_arm(cmd.frame)
        return twin.push(cmd.targets_m[:1500], record_every=1).force_n

    with PushTwin(spec.ground, dataclasses.replace(spec.rock, mass_kg=heavier), PARAMS.physics,
                  PARAMS.arm) as twin:
        compiled = push(twin)
    with PushTwin(spec.ground, spec.rock, PARAMS.physics, PARAMS.arm) as twin:
        push(twin)
        twin.reset()
        twin.set_rock_mass(heavier)
        shared = push(twin)
    np.testing.assert_allclose(shared, compiled, rtol=0, atol=1e-8)


def test_the_median_member_is_a_typical_twin_of_the_majority_outcome() -> None:
    from types import SimpleNamespace

    from workbench.replay.band import median_member

    # A held rock: 13 twins hold and fit the log well, 3 creep (moved) and fit it badly.
    errors = [0.004, 0.005, 0.006, 0.30, 0.007, 0.008, 0.35, 0.009, 0.010, 0.011, 0.40, 0.012, 0.013,
              0.014, 0.015, 0.016]
    comps = [SimpleNamespace(nrmse_50ms=e) for e in errors]
    moved = [e > 0.1 for e in errors]
    chosen = median_member(comps, moved)  # type: ignore[arg-type]
    assert not moved[chosen]
    assert errors[chosen] == 0.01  # the median of the 13 held twins' errors
    assert errors[median_member(comps)] == 0.011  # without outcomes: the median of all 16  # type: ignore[arg-type]
    tie = [True] * 8 + [False] * 8
    assert median_member(comps, tie) == median_member(comps)  # type: ignore[arg-type]
