"""Calibration recovers a known friction coefficient from pushes of a twin with the true shape."""

from __future__ import annotations

import pytest
from replaycases import experiment, truth_case

from workbench.replay import ReplayParams, calibrate, mean_error, replay_case


@pytest.mark.slow
def test_calibration_recovers_mu_within_five_percent_and_improves_held_out_error() -> None:
    fit = [truth_case(experiment(i, mu=0.45, seed=2)) for i in (9, 15)]
    held = [truth_case(experiment(10, mu=0.45, seed=2))]
    res = calibrate(fit, ReplayParams(), ["physics.mu_static"], xtol=0.002, max_evaluations=25)
    assert res.params.physics.mu_static == pytest.approx(0.45, rel=0.05)
    # the kinetic coefficient followed in proportion, as the simulator's was set (3/4 of mu_static)
    assert res.params.physics.mu_kinetic == pytest.approx(0.75 * res.params.physics.mu_static)
    assert res.objective < res.initial_objective
    nominal = ReplayParams().physics.mu_static
    assert res.path[0].values["physics.mu_static"] == pytest.approx(nominal)  # starts at the nominal value
    before = mean_error([replay_case(c, ReplayParams()) for c in held])
    after = mean_error([replay_case(c, res.params) for c in held])
    assert after < before
