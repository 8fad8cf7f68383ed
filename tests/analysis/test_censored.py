"""The censored Bayesian model reads a held rock's peak as a lower bound: it recovers a linear law
that a force limit cuts off, where treating the capped peaks as exact flattens it; scoring treats
the bounds the same way."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.linear_model import BayesianRidge

from workbench.analysis import FitConfig, decision_metrics, fit_estimator, regression_metrics
from workbench.analysis.censored import CensoredBayesianRegression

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
    model = CensoredBayesianRegression().fit(x, y, np.ones(50, dtype=bool))  # every rock held
    assert not model.used_bounds_
    assert model.n_censored_ == 0
    np.testing.assert_allclose(model.predict(x), BayesianRidge().fit(x, y).predict(x), atol=0.01)
    assert CensoredBayesianRegression().fit(x, y, np.arange(50) > 1).used_bounds_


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
