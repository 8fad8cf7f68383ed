"""The fit recovers a known linear law: coefficients within their reported posterior uncertainty,
predictive intervals that cover their nominal share of new runs; estimators are picked by name."""

from __future__ import annotations

import numpy as np
import pytest
from pushdata import INTERCEPT_N, LAW, linear_campaign

from workbench.analysis import (
    DEFAULT_FEATURES,
    ESTIMATORS,
    FEATURE_COLUMNS,
    VIF_COLLINEAR,
    FitConfig,
    Matrices,
    coefficients,
    fit_and_evaluate,
    fit_estimator,
    predict_normal,
    regression_metrics,
    split_indices,
    variance_inflation,
)
from workbench.core.errors import ConfigError


def _rows(n_runs: int, seed: int, noise_n: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    camp = linear_campaign(n_runs, 1, seed=seed, noise_n=noise_n)
    cols = [FEATURE_COLUMNS.index(f) for f in DEFAULT_FEATURES]
    return camp.frame_features[:, 0, cols], camp.f_max_n, np.arange(n_runs)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_fit_recovers_the_laws_coefficients_within_their_reported_uncertainty(seed: int) -> None:
    x, y, _g = _rows(3000, seed)
    model = fit_estimator(FitConfig(), x, y)
    coefs, intercept = coefficients(model, DEFAULT_FEATURES)
    assert set(coefs) == set(DEFAULT_FEATURES)
    for name, c in coefs.items():
        true = LAW.get(name, 0.0)
        assert abs(c.coef_original - true) <= 3.5 * c.std_original, name
        assert c.std_original > 0
    assert intercept is not None
    assert model.predict(np.zeros((1, x.shape[1])))[0] == pytest.approx(intercept)  # in original units
    centre = x.mean(axis=0, keepdims=True)
    law = INTERCEPT_N + sum(LAW.get(f, 0.0) * centre[0, j] for j, f in enumerate(DEFAULT_FEATURES))
    assert model.predict(centre)[0] == pytest.approx(law, abs=0.15)


def test_standardised_coefficients_are_the_original_ones_times_the_feature_spread() -> None:
    x, y, _g = _rows(2000, 4)
    coefs, _ = coefficients(fit_estimator(FitConfig(), x, y), DEFAULT_FEATURES)
    for j, name in enumerate(DEFAULT_FEATURES):
        assert coefs[name].coef == pytest.approx(coefs[name].coef_original * x[:, j].std(), rel=1e-6)
        assert coefs[name].std == pytest.approx(coefs[name].std_original * x[:, j].std(), rel=1e-6)


def test_predictive_intervals_cover_their_nominal_share_of_new_runs() -> None:
    x, y, g = _rows(12000, 7, noise_n=1.5)
    train, test = split_indices("run", g, 0.3, seed=0)
    model = fit_estimator(FitConfig(), x[train], y[train])
    mean, std = predict_normal(model, x[test])
    m = regression_metrics(y[test], mean, std)
    assert abs(m["coverage_68"] - 0.68) <= 0.05
    assert abs(m["coverage_95"] - 0.95) <= 0.05
    assert m["mean_std_n"] == pytest.approx(1.5, rel=0.05)
    assert m["r2"] > 0.8


def test_the_gaussian_process_plugs_in_by_name_and_predicts_a_distribution() -> None:
    x, y, _g = _rows(400, 5)
    cfg = FitConfig(estimator="gaussian_process", max_gp_samples=200)
    model = fit_estimator(cfg, x, y)
    assert model.named_steps["model"].X_train_.shape[0] == 200  # trained on the capped subset
    mean, std = predict_normal(model, x[:50])
    assert np.all(std > 0)
    assert regression_metrics(y[:50], mean, std)["r2"] > 0.5
    assert coefficients(model, DEFAULT_FEATURES) == ({}, None)


def test_estimators_are_listed_and_an_unknown_name_is_a_config_error() -> None:
    assert {"bayesian_ridge", "gaussian_process"} <= set(ESTIMATORS)
    assert ESTIMATORS["bayesian_ridge"].linear
    with pytest.raises(ConfigError, match=r"'model\.estimator' must be one of"):
        FitConfig(estimator="random_forest")
    with pytest.raises(ConfigError, match="unknown feature 'mass_kg'"):
        FitConfig(features=("volume_m3", "mass_kg"))


def test_the_variance_inflation_factor_flags_a_feature_that_others_explain() -> None:
    rng = np.random.default_rng(7)
    a, b = rng.normal(size=(2, 5000))
    c = a + b + rng.normal(scale=0.1, size=5000)  # nearly a + b, like volume and the box dimensions
    vif = variance_inflation(np.column_stack([a, b, c, rng.normal(size=5000)]))
    assert vif[3] == pytest.approx(1.0, abs=0.01)  # independent of the rest
    assert min(vif[:3]) > VIF_COLLINEAR
    assert np.isinf(variance_inflation(np.column_stack([a, 2 * a]))).all()
    assert variance_inflation(np.column_stack([a, np.ones(5000)]))[1] == np.inf  # constant
    assert variance_inflation(a[:, None]).tolist() == [1.0]


def test_a_fit_reports_each_coefficient_s_vif() -> None:
    x, y, g = _rows(600, 5)
    data = Matrices(x, y, g.astype(np.int64), np.ones(len(y), dtype=bool))
    _, ev = fit_and_evaluate(data, FitConfig())
    vifs = {n: c.vif for n, c in ev.coefficients.items()}
    assert set(vifs) == set(DEFAULT_FEATURES)
    np.testing.assert_allclose(list(vifs.values()), variance_inflation(x))
    assert ev.as_dict()["coefficients"]["volume_m3"]["vif"] == pytest.approx(vifs["volume_m3"])
