"""The default model's uncertainty counts runs, not frames: a run's frames share its f_max and see
the same rock, so its posterior is widened to the spread of the fit over runs (a leave-one-run-out
jackknife). Its 95 % intervals then cover the truth about 95 % of the time, where the same fit with
every frame counted as independent covers the true coefficients about a third of the time. The fit
itself, and so every prediction's mean, is the same. A quick version of ``bench/bench_sbc.py``."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.analysis import (
    ESTIMATORS,
    CalibrationCampaign,
    CalibrationSetup,
    FitConfig,
    Matrices,
    calibration_campaign,
    coefficients,
    coverage_study,
    fit_and_evaluate,
    fit_estimator,
    p_pushable,
    predict_normal,
    predict_split,
)
from workbench.analysis.censored import CensoredBayesianRegression, _design_effect

SETUP = CalibrationSetup()
FOUR = ("cx", "cy", "cz", "volume_m3")


def _campaign(seed: int = 0, n_runs: int = 40) -> CalibrationCampaign:
    rng = np.random.default_rng(seed)
    coef = rng.normal(scale=SETUP.coef_sd_n, size=SETUP.n_features) / SETUP.feature_scales
    return calibration_campaign(SETUP, coef, n_runs, rng)


def test_the_default_fits_every_frame_and_measures_its_uncertainty_over_runs() -> None:
    camp = _campaign()
    assert camp.censored.any()
    assert ESTIMATORS["censored_bayes"].grouped
    assert not ESTIMATORS["bayesian_ridge"].grouped  # the study's model, as published
    runs = fit_estimator(FitConfig(), camp.x, camp.y, camp.censored, camp.groups)
    frames = fit_estimator(FitConfig(), camp.x, camp.y, camp.censored)  # every frame independent
    assert runs.named_steps["model"].n_runs_ == 40
    assert frames.named_steps["model"].n_runs_ == 800
    np.testing.assert_allclose(runs.named_steps["model"].coef_, frames.named_steps["model"].coef_)
    # the same law, but the frame-level standard deviations are about sqrt(20 frames) too small
    c_runs, _ = coefficients(runs, SETUP.feature_names)
    c_frames, _ = coefficients(frames, SETUP.feature_names)
    for name in SETUP.feature_names:
        assert c_runs[name].coef == pytest.approx(c_frames[name].coef)
        assert 3.0 < c_runs[name].std / c_frames[name].std < 7.0
    # predictions: the same means, wider intervals, so P(pushable) is less sure of itself
    mean_r, std_r = predict_normal(runs, camp.x)
    mean_f, std_f = predict_normal(frames, camp.x)
    np.testing.assert_allclose(mean_r, mean_f)
    assert np.all(std_r >= std_f)
    p_r, p_f = p_pushable(mean_r, std_r, 20.0), p_pushable(mean_f, std_f, 20.0)
    assert np.all(np.abs(p_r - 0.5) <= np.abs(p_f - 0.5) + 1e-12)


def test_copies_of_a_runs_frames_add_no_information() -> None:
    # 200 runs of 10 identical frames: the run-level spread is that of a fit on one frame per run
    rng = np.random.default_rng(4)
    x1 = rng.normal(size=(200, 3))
    y1 = 5.0 + x1 @ np.array([2.0, -1.0, 0.5]) + rng.normal(size=200)
    x, y, g = np.repeat(x1, 10, axis=0), np.repeat(y1, 10), np.repeat(np.arange(200), 10)
    one = CensoredBayesianRegression().fit(x1, y1)
    runs = CensoredBayesianRegression().fit(x, y, groups=g)
    frames = CensoredBayesianRegression().fit(x, y)
    ratio = np.sqrt(np.diag(runs.sigma_) / np.diag(one.sigma_))
    assert np.all((ratio > 0.8) & (ratio < 1.25))
    assert np.all(np.sqrt(np.diag(frames.sigma_) / np.diag(one.sigma_)) < 0.35)  # about 1 / sqrt(10)
    assert runs.design_effect_ == pytest.approx(10.0)
    assert runs.noise_std_ == pytest.approx(one.noise_std_, rel=0.01)


def test_the_design_effect_is_the_frames_per_run_when_they_share_their_residual() -> None:
    rng = np.random.default_rng(5)
    run = np.repeat(np.arange(50), 8).astype(np.intp)
    counts = np.full(50, 8, dtype=np.intp)
    assert _design_effect(np.repeat(rng.normal(size=50), 8), run, counts) == pytest.approx(8.0)
    assert _design_effect(rng.normal(size=400), run, counts) == pytest.approx(1.0, abs=0.5)
    assert _design_effect(rng.normal(size=50), np.arange(50).astype(np.intp),
                          np.ones(50, dtype=np.intp)) == 1.0


def test_fewer_runs_than_coefficients_leave_directions_as_wide_as_one_sample_per_run() -> None:
    camp = _campaign(3, n_runs=4)  # 4 runs, 5 coefficients: the jackknife cannot see every direction
    runs = CensoredBayesianRegression().fit(camp.x, camp.y, camp.censored, camp.groups)
    frames = CensoredBayesianRegression().fit(camp.x, camp.y, camp.censored)
    assert np.all(np.isfinite(runs.sigma_))
    assert np.all(np.diag(runs.sigma_) >= np.diag(frames.sigma_))
    assert np.max(np.diag(runs.sigma_) / np.diag(frames.sigma_)) >= 0.9 * 20


def test_the_evaluation_and_the_final_model_measure_over_runs() -> None:
    camp = _campaign(2, n_runs=30)
    data = Matrices(camp.x, camp.y, camp.groups, np.ones(camp.y.size, dtype=bool), camp.censored)
    cfg = FitConfig(features=FOUR, cv_folds=3)
    model, ev = fit_and_evaluate(data, cfg)
    assert model.named_steps["model"].n_runs_ == 30
    frames, _ = coefficients(fit_estimator(cfg, camp.x, camp.y, camp.censored), FOUR)
    for name, c in ev.coefficients.items():
        assert c.coef == pytest.approx(frames[name].coef)
        assert c.std > 3.0 * frames[name].std, name
    # each split's test side is predicted by a fit that measured its uncertainty over runs
    train, test = (np.flatnonzero(camp.groups < 20), np.flatnonzero(camp.groups >= 20))
    split = predict_split(data, cfg, train, test)
    plain = fit_estimator(cfg, camp.x[train], camp.y[train], camp.censored[train])
    mean, std = predict_normal(plain, camp.x[test])
    np.testing.assert_allclose(split.mean, mean)
    assert np.mean(split.std) > 1.2 * np.mean(std)


def test_simulation_based_calibration_quick() -> None:
    """30 replications (the bench runs 200): the run-level 95 % intervals cover the true coefficients
    and the held-out runs' forces at least 80 % of the time, the frame-level coefficient intervals
    less than 70 % (they are about sqrt(20) too narrow)."""
    res = coverage_study(SETUP, ("frames", "runs"), 30, seed=16)
    old, new = res["frames"], res["runs"]
    assert 0.05 < new.held_share < 0.5  # rocks held: the censored likelihood is exercised
    assert new.coef_coverage_all >= 0.8
    assert np.all(new.coef_coverage >= 0.7)
    assert new.pi_force >= 0.8
    assert new.pi_moved >= 0.8
    assert old.coef_coverage_all < 0.7
    assert np.all(new.reported_std > 3.0 * old.reported_std)
    np.testing.assert_allclose(new.actual_std, old.actual_std)  # the same fit
    assert new.n_warnings == 0
