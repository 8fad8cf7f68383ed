"""The censored Bayesian model reads a held rock's peak as a lower bound: it recovers a linear law
that a force limit cuts off, where treating the capped peaks as exact flattens it; scoring treats
the bounds the same way. Its likelihood is computed in log space, finite wherever the optimiser looks,
and a fit with too few rows for its features stops at a noise floor and says so."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from sklearn.linear_model import BayesianRidge

from workbench.analysis import FitConfig, FitWarning, decision_metrics, fit_estimator, regression_metrics
from workbench.analysis.censored import CensoredBayesianRegression, _terms

TRUE_W = np.array([6.0, -2.0, 0.0, 3.0])
TRUE_B = 17.0
LIMIT = 20.0


def _law(n: int, seed: int, noise: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, TRUE_W.size))
    return x, TRUE_B + x @ TRUE_W + rng.normal(scale=noise, size=n)


def _capped(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """What the arm measures: the force needed, or its limit plus a little when the rock holds."""
    held = f > LIMIT
    return np.where(held, LIMIT + 0.5, f), held


def test_without_censored_rows_it_is_bayesian_linear_regression() -> None:
    x, y = _law(2000, 0)
    ours = CensoredBayesianRegression().fit(x, y)
    ref = BayesianRidge().fit(x, y)
    np.testing.assert_allclose(ours.coef_, ref.coef_, atol=0.01)
    assert ours.intercept_ == pytest.approx(ref.intercept_, abs=0.01)
    np.testing.assert_allclose(np.sqrt(np.diag(ours.sigma_)), np.sqrt(np.diag(ref.sigma_)), rtol=0.05)
    assert ours.noise_std_ == pytest.approx(ref.alpha_ ** -0.5, rel=0.02)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_law_cut_off_at_the_force_limit_is_recovered_from_the_held_rows_as_bounds(seed: int) -> None:
    x, f = _law(3000, seed)
    y, held = _capped(f)
    assert 0.25 < held.mean() < 0.6  # a good share of the rocks held
    model = CensoredBayesianRegression().fit(x, y, held)
    sd = np.sqrt(np.diag(model.sigma_))
    assert np.all(np.abs(model.coef_ - TRUE_W) <= 4 * sd + 0.02)
    assert model.intercept_ == pytest.approx(TRUE_B, abs=0.3)
    assert model.noise_std_ == pytest.approx(1.5, rel=0.1)
    assert model.n_censored_ == int(held.sum())
    # the same rows read as exact targets: every effect shrinks towards zero
    naive = BayesianRidge().fit(x, y)
    big = np.abs(TRUE_W) > 0
    assert np.all(np.abs(naive.coef_[big]) < 0.85 * np.abs(TRUE_W[big]))


def test_its_predictive_intervals_cover_the_force_new_rocks_need() -> None:
    x, f = _law(6000, 4)
    y, held = _capped(f)
    model = CensoredBayesianRegression().fit(x[:4000], y[:4000], held[:4000])
    mean, std = model.predict(x[4000:], return_std=True)
    inside = np.abs(f[4000:] - mean) <= 1.959963984540054 * std
    assert abs(inside.mean() - 0.95) <= 0.02


def test_it_plugs_in_by_name_and_takes_the_censoring_from_the_fit() -> None:
    x, f = _law(800, 5)
    y, held = _capped(f)
    pipe = fit_estimator(FitConfig(estimator="censored_bayes"), x, y, held)
    assert pipe.named_steps["model"].n_censored_ == int(held.sum())
    plain = fit_estimator(FitConfig(estimator="bayesian_ridge"), x, y, held)  # cannot use it: exact
    assert plain.predict(x[:5]).shape == (5,)
    assert FitConfig().estimator == "censored_bayes"


def test_with_fewer_than_two_exact_rows_every_row_is_fitted_as_exact() -> None:
    x, _ = _law(50, 6)
    y = 21.0 + 0.1 * x[:, 0]
    with pytest.warns(FitWarning, match="noise floor"):  # noiseless targets: nothing left to measure
        model = CensoredBayesianRegression().fit(x, y, np.ones(50, dtype=bool))  # every rock held
    assert not model.used_bounds_
    assert model.n_censored_ == 0
    np.testing.assert_allclose(model.predict(x), BayesianRidge().fit(x, y).predict(x), atol=0.01)
    with pytest.warns(FitWarning):
        assert CensoredBayesianRegression().fit(x, y, np.arange(50) > 1).used_bounds_


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("s", [1e-8, 1.0, 1e8])
def test_the_likelihood_is_finite_and_silent_for_any_prediction_and_noise(s: float) -> None:
    # far below a bound (u down to -1e20), far above it, at it; exact rows far off: log space throughout
    z = np.array([-1e12, 1e12, 20.0, 3.0, -1e12, 1e12])
    y = np.array([20.0, 20.0, 20.0, 20.0, 5.0, 5.0])
    cens = np.array([True, True, True, True, False, False])
    with np.errstate(all="raise"):
        nll, gz, g_log_s, hz = _terms(z, y, cens, s)
    assert np.isfinite(nll)
    assert np.isfinite(g_log_s)
    assert np.all(np.isfinite(gz))
    assert np.all(np.isfinite(hz))
    assert np.all(hz >= 0)
    # the inverse Mills ratio phi(u) / Phi(u) is about -u far below the bound, 0 far above it
    assert gz[0] == pytest.approx(-((20.0 + 1e12) / s) / s, rel=1e-6)
    assert gz[1] == 0.0


def test_the_likelihood_gradient_matches_finite_differences() -> None:
    rng = np.random.default_rng(8)
    y = rng.normal(20.0, 3.0, size=12)
    cens = np.arange(12) % 3 == 0
    z = y + rng.normal(0.0, 4.0, size=12)
    s = 2.5
    _nll, gz, g_log_s, _hz = _terms(z, y, cens, s)
    h = 1e-6
    for i in range(12):
        dz = np.zeros(12)
        dz[i] = h
        fd = (_terms(z + dz, y, cens, s)[0] - _terms(z - dz, y, cens, s)[0]) / (2 * h)
        assert gz[i] == pytest.approx(fd, rel=1e-5, abs=1e-7)
    fd_s = (_terms(z, y, cens, s * math.exp(h))[0] - _terms(z, y, cens, s * math.exp(-h))[0]) / (2 * h)
    assert g_log_s == pytest.approx(fd_s, rel=1e-5)


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_exact_targets_it_can_fit_exactly_stop_the_noise_at_its_floor_with_a_warning() -> None:
    # three runs of five identical frames, four features: two moved, one held. Without a floor on s
    # the exact runs are fitted exactly and the likelihood grows without limit as s -> 0
    rng = np.random.default_rng(0)
    x = np.repeat(rng.normal(size=(3, 4)), 5, axis=0)
    y = np.repeat([3.0, 7.0, 20.0], 5)
    held = np.repeat([False, False, True], 5)
    with pytest.warns(FitWarning, match="noise floor"):
        model = CensoredBayesianRegression().fit(x, y, held)
    assert model.noise_at_floor_
    floor = 1e-3 * np.std(y)  # the mode stops there; the reported s adds the degrees of freedom used
    assert floor <= model.noise_std_ <= floor * math.sqrt(y.size)
    mean, std = model.predict(rng.normal(size=(50, 4)), return_std=True)
    assert np.all(np.isfinite(mean))
    assert np.all(np.isfinite(std))
    assert np.all(np.abs(mean) < 1e3)  # a few runs cannot place a law, but it does not explode


def test_real_noise_never_reaches_the_floor() -> None:
    x, f = _law(300, 9)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = CensoredBayesianRegression().fit(x, *_capped(f))
    assert not model.noise_at_floor_


def test_a_bound_is_met_by_any_prediction_above_it_and_a_held_rock_is_never_pushable() -> None:
    y = np.array([21.0, 21.0, 5.0])
    cens = np.array([True, True, False])
    mean = np.array([60.0, 18.0, 6.0])
    m = regression_metrics(y, mean, np.full(3, 1.0), cens)
    assert m["mae"] == pytest.approx((0.0 + 3.0 + 1.0) / 3)
    assert m["n_censored"] == 2
    assert m["coverage_95"] == pytest.approx(2 / 3)  # 60 >= 21; 18 + 1.96 < 21; |5 - 6| <= 1.96
    held_low = decision_metrics(np.array([19.5, 5.0]), np.array([1.0, 1.0]), 20.0, 0.5,
                                np.array([True, False]))
    assert held_low["n_pushable"] == 1  # held at 19.5 N: not pushable, whatever the peak
    assert held_low["precision"] == pytest.approx(0.5)
