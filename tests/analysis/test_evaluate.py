"""Fit and evaluate: both splits and grouped CV are reported, the headline split's numbers sit at the
top of the JSON record with the coefficients, and the final model is fitted on every row."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pushdata import LAW, linear_campaign

from workbench.analysis import DEFAULT_FEATURES, FEATURE_COLUMNS, FitConfig, Matrices, fit_and_evaluate
from workbench.core.errors import AnalysisError

KEYS = {"split", "n_train", "n_test", "r2", "mae", "rmse", "coverage_68", "coverage_95", "accuracy",
        "precision", "recall", "f1", "coefficients"}


def _data(n_runs: int = 120, frames: int = 4, seed: int = 0) -> Matrices:
    camp = linear_campaign(n_runs, frames, seed=seed, jitter=0.05)
    cols = [FEATURE_COLUMNS.index(f) for f in DEFAULT_FEATURES]
    x = camp.frame_features[:, :, cols].reshape(-1, len(cols))
    y = np.repeat(camp.f_max_n, frames)
    return Matrices(x, y, np.repeat(np.arange(n_runs), frames), np.ones(y.size, dtype=bool))


def test_the_json_record_has_the_headline_metrics_and_every_coefficient() -> None:
    _model, ev = fit_and_evaluate(_data(), FitConfig(cv_folds=4))
    doc = json.loads(json.dumps(ev.as_dict()))
    assert set(doc) >= KEYS
    assert doc["split"] == "run"
    assert doc["n_train"] + doc["n_test"] == 480
    assert set(doc["coefficients"]) == set(DEFAULT_FEATURES)
    assert set(doc["coefficients"]["volume_m3"]) == {"coef", "std", "coef_original", "std_original", "vif"}
    assert set(doc["splits"]) == {"run", "random"}
    assert doc["splits"]["run"]["shared_runs"] == 0
    assert doc["splits"]["random"]["shared_runs"] > 0
    assert doc["cv"]["k"] == 4
    assert len(doc["cv"]["folds"]) == 4
    assert doc["r2"] == doc["splits"]["run"]["r2"]
    assert doc["r2"] > 0.8


def test_the_random_split_can_be_the_headline() -> None:
    _model, ev = fit_and_evaluate(_data(), FitConfig(split="random", cv_folds=0))
    assert ev.as_dict()["split"] == "random"
    assert ev.cv is None
    assert set(ev.splits) == {"random", "run"}


def test_the_final_model_is_fitted_on_every_row() -> None:
    data = _data()
    model, ev = fit_and_evaluate(data, FitConfig(cv_folds=0))
    assert ev.n_rows == 480
    assert model.named_steps["scaler"].n_samples_seen_ == 480
    assert ev.coefficients["volume_m3"].coef_original == pytest.approx(LAW["volume_m3"], rel=0.1)


def test_one_run_is_not_enough_for_the_run_split() -> None:
    data = _data(n_runs=1, frames=20)
    with pytest.raises(AnalysisError, match="run split needs at least 2 runs"):
        fit_and_evaluate(data, FitConfig())
    _model, ev = fit_and_evaluate(data, FitConfig(split="random", cv_folds=0))
    assert set(ev.splits) == {"random"}
