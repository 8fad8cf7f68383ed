"""Fit and evaluate: both splits and grouped CV are reported, the headline split's numbers sit at the
top of the JSON record with the coefficients, and the final model is fitted on every row. With too few
runs for the features the evaluation says so, and no metric is printed that is not a number a person
can read."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from pushdata import LAW, linear_campaign

from workbench.analysis import (
    DEFAULT_FEATURES,
    FEATURE_COLUMNS,
    FitConfig,
    FitWarning,
    Matrices,
    WarningLog,
    collect_warnings,
    fit_and_evaluate,
)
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


NAMED = ("r2_moved", "mae_moved", "rmse_moved", "n_moved", "r2_all", "r2_censored", "mae_censored",
         "rmse_censored", "n_censored")


def test_every_split_and_the_pooled_cv_carry_the_metrics_under_their_own_names() -> None:
    _model, ev = fit_and_evaluate(_tiny(30, 5), FitConfig(cv_folds=3))  # half the runs held
    doc = json.loads(json.dumps(ev.as_dict()))
    for where in (doc, doc["splits"]["run"], doc["splits"]["random"], doc["cv"]["pooled"]):
        assert set(NAMED) <= set(where)
        assert where["n_censored"] > 0
        assert where["r2"] == where["r2_censored"]
        assert where["mae"] == where["mae_censored"]
        assert where["r2_moved"] != where["r2_all"]
    assert doc["r2_moved"] == doc["splits"]["run"]["r2_moved"]
    assert doc["n_moved"] + doc["n_censored"] == doc["n_test"]


def test_with_no_held_rock_in_the_test_set_every_r2_agrees() -> None:
    _model, ev = fit_and_evaluate(_data(), FitConfig(cv_folds=3))
    assert ev.cv is not None
    for m in (*(s.metrics for s in ev.splits.values()), ev.cv.pooled):
        assert m["n_censored"] == 0
        assert m["r2"] == m["r2_moved"] == m["r2_all"] == m["r2_censored"]
        assert m["mae"] == m["mae_moved"] == m["mae_censored"]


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


def _tiny(n_runs: int = 6, frames: int = 20, seed: int = 3) -> Matrices:
    """A few runs, half of them held at a limit (their targets lower bounds), like a 6-run campaign."""
    data = _data(n_runs, frames, seed)
    f_run = data.y[::frames]
    limit = float(np.median(f_run))
    held = np.repeat(f_run > limit, frames)
    return Matrices(data.x, np.where(held, limit, data.y), data.groups, data.kept, held)


def _finite_or_none_with_reason(doc: dict) -> None:
    """Every metric of the JSON record is a finite number, or None with its reason under 'unavailable'."""
    cv = doc["cv"]
    places = [(doc, doc["unavailable"]), (cv["mean"], cv["unavailable"]),
              (cv["pooled"], cv["pooled_unavailable"]),
              *((s, s["unavailable"]) for s in doc["splits"].values()),
              *((f, f["unavailable"]) for f in cv["folds"])]
    for metrics, reasons in places:
        for key in ("r2", "mae", "rmse", "coverage_68", "coverage_95", "accuracy", "f1"):
            value = metrics[key]
            if value is None:
                assert reasons[key], key
            else:
                assert math.isfinite(value), key
                assert abs(value) < 1e3, key


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_six_runs_give_a_warning_and_only_metrics_a_person_can_read() -> None:
    _model, ev = fit_and_evaluate(_tiny(), FitConfig())
    doc = json.loads(json.dumps(ev.as_dict(), allow_nan=False))
    assert doc["warnings"] == list(ev.warnings)
    assert doc["warnings"][0].startswith("too few runs for the features: 6 runs (3 with an exact f_max, 3 "
                                         "held")
    assert any(w.startswith("few runs held out: the run split tests 2 run(s)") for w in ev.warnings)
    assert doc["adequacy"] == {"n_runs": 6, "n_exact_runs": 3, "n_rows": 120, "n_features": 6,
                               "runs_per_feature": 1.0, "min_runs_per_feature": 5, "enough": False}
    _finite_or_none_with_reason(doc)
    # a fold of one run has no R2 (its frames share one f_max): the folds' mean says why, the pooled
    # out-of-fold predictions of all six runs give one
    assert doc["cv"]["n_defined"]["r2"] < doc["cv"]["k"]
    assert doc["cv"]["pooled"]["r2"] is not None
    assert all("\n" not in w for w in ev.warnings)


def test_enough_runs_for_the_features_give_no_warnings() -> None:
    _model, ev = fit_and_evaluate(_data(), FitConfig(cv_folds=4))
    assert ev.warnings == ()
    assert ev.adequacy is not None
    assert ev.adequacy.enough
    assert ev.headline.unavailable == {}
    assert ev.cv is not None
    assert ev.cv.n_defined["r2"] == 4
    assert ev.cv.pooled["r2"] == pytest.approx(ev.cv.mean["r2"], abs=0.05)


def test_a_warning_raised_while_fitting_is_one_line_naming_the_fits() -> None:
    data = _data(40, 3)
    exact = Matrices(data.x, 4.0 + 900.0 * data.x[:, 3], data.groups, data.kept)  # volume alone, no noise
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing escapes as a raw warning
        _model, ev = fit_and_evaluate(exact, FitConfig(cv_folds=2))  # noiseless: the noise floor
    floor = [w for w in ev.warnings if "noise floor" in w]
    assert len(floor) == 1
    assert floor[0].endswith("(run split, random split, CV fold 1 of 2, CV fold 2 of 2, final fit)")


def test_collected_warnings_become_lines_and_deprecations_pass_through() -> None:
    log = WarningLog()
    with warnings.catch_warnings(record=True) as passed:
        warnings.simplefilter("always")
        with collect_warnings(log, "final fit"):
            warnings.warn("old", DeprecationWarning, stacklevel=1)
            np.exp(np.array([1000.0]))
            warnings.warn(FitWarning("shaky"), stacklevel=1)
    assert [(w.category, str(w.message)) for w in passed] == [(DeprecationWarning, "old")]
    lines = log.lines()
    assert lines[0].startswith("numerical problem while fitting: overflow encountered in exp (at ")
    assert lines[0].endswith("(final fit)")
    assert lines[1] == "shaky (final fit)"
