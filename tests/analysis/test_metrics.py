"""Metrics: regression errors, interval coverage and the pushable decision at delta."""

from __future__ import annotations

import math

import numpy as np
import pytest

from workbench.analysis import (
    R2_FLOOR,
    Z68,
    Z95,
    decision_metrics,
    metric_reasons,
    p_pushable,
    regression_metrics,
)


def test_perfect_predictions_score_perfectly() -> None:
    y = np.array([1.0, 5.0, 25.0, 30.0])
    m = regression_metrics(y, y, np.ones(4))
    assert (m["r2"], m["mae"], m["rmse"], m["coverage_68"], m["coverage_95"]) == (1.0, 0.0, 0.0, 1.0, 1.0)


def test_errors_and_coverage_are_measured_against_the_predicted_spread() -> None:
    y = np.zeros(4)
    mean = np.array([0.5, -0.5, 1.5, -3.0])
    m = regression_metrics(y, mean, np.ones(4))
    assert m["mae"] == pytest.approx(5.5 / 4)
    assert m["rmse"] == pytest.approx(math.sqrt((0.25 + 0.25 + 2.25 + 9) / 4))
    assert m["coverage_68"] == 0.5  # |err| <= 0.994 sd
    assert m["coverage_95"] == 0.75  # |err| <= 1.96 sd
    assert math.isnan(m["r2"])  # constant truth
    assert abs(Z68 - 0.9945) < 1e-4
    assert abs(Z95 - 1.96) < 1e-3


def test_p_pushable_is_the_normal_probability_below_delta() -> None:
    p = p_pushable([20.0, 10.0, 30.0, 19.0], [2.0, 5.0, 5.0, 0.0], 20.0)
    assert p.tolist() == pytest.approx([0.5, 0.97725, 0.02275, 1.0], abs=1e-5)


def test_decisions_count_pushable_as_the_positive_class() -> None:
    y = np.array([5.0, 15.0, 25.0, 35.0, 18.0])  # pushable: 5, 15, 18
    p = np.array([0.9, 0.2, 0.7, 0.1, 0.6])  # predicted pushable: 5, 25, 18
    m = decision_metrics(y, p, 20.0, 0.5)
    assert m["accuracy"] == pytest.approx(3 / 5)
    assert m["precision"] == pytest.approx(2 / 3)
    assert m["recall"] == pytest.approx(2 / 3)
    assert m["f1"] == pytest.approx(2 / 3)
    none = decision_metrics(y, np.zeros(5), 20.0, 0.5)
    assert (none["precision"], none["recall"], none["f1"]) == (0.0, 0.0, 0.0)


def test_r2_of_one_runs_frames_is_not_available_rather_than_a_30_digit_number() -> None:
    # 21 frames share the run's f_max; their mean differs from it by rounding, which R2 divided by
    y = np.full(21, 20.630999999999997)
    y += np.array([0.0, 3.552713678800501e-15] * 10 + [0.0])
    m = regression_metrics(y, y + 0.5, np.ones(21))
    assert math.isnan(m["r2"])
    assert m["mae"] == pytest.approx(0.5)
    assert "do not vary" in metric_reasons(m, y, y + 0.5)["r2"]


def test_r2_needs_exact_targets_a_set_of_bounds_only_has_none() -> None:
    y = np.array([20.1, 20.6, 21.3])
    held = np.ones(3, dtype=bool)
    m = regression_metrics(y, np.array([30.0, 25.0, 40.0]), np.ones(3), held)
    assert math.isnan(m["r2"])  # before: 1.0, for predictions that merely clear the bounds
    assert m["mae"] == 0.0
    assert "lower bounds" in metric_reasons(m, y, np.array([30.0, 25.0, 40.0]), held)["r2"]


def test_an_absurd_r2_is_not_available_and_a_merely_bad_one_is_kept() -> None:
    y = np.array([10.0, 10.001, 10.002, 10.0])
    mean = y + np.array([1.0, -1.0, 1.0, -1.0])
    m = regression_metrics(y, mean, np.ones(4))
    assert math.isnan(m["r2"])  # 1 - 4 / 2.75e-6
    assert "barely vary" in metric_reasons(m, y, mean)["r2"]
    bad = regression_metrics(np.array([1.0, 2.0, 3.0]), np.array([3.0, 2.0, 1.0]), np.ones(3))
    assert bad["r2"] == pytest.approx(-3.0)
    assert R2_FLOOR < -3.0


def test_every_metric_that_is_not_a_number_has_a_reason() -> None:
    y = np.array([1.0, 2.0, 3.0])
    mean = np.array([1.0, np.nan, 3.0])
    m = regression_metrics(y, mean, np.ones(3))
    reasons = metric_reasons(m, y, mean)
    assert {k for k, v in m.items() if not math.isfinite(v)} == set(reasons)
    assert reasons["mae"] == "1 of 3 predictions are not finite numbers"
    empty = regression_metrics(np.empty(0), np.empty(0), np.empty(0))
    assert set(metric_reasons(empty, np.empty(0), np.empty(0)).values()) == {"no test rows"}
    assert metric_reasons(regression_metrics(y, y, np.ones(3)), y, y) == {}


NAMED = ("r2_moved", "mae_moved", "rmse_moved", "n_moved", "r2_all", "r2_censored", "mae_censored",
         "rmse_censored", "n_censored")


def test_with_no_held_rock_every_r2_is_the_same_number() -> None:
    rng = np.random.default_rng(0)
    y = rng.normal(10.0, 3.0, size=50)
    mean = y + rng.normal(0.0, 1.0, size=50)
    for held in (None, np.zeros(50, dtype=bool)):
        m = regression_metrics(y, mean, np.ones(50), held)
        assert set(NAMED) <= set(m)
        assert m["r2"] == m["r2_moved"] == m["r2_all"] == m["r2_censored"]
        assert 0.5 < m["r2"] < 1.0
        assert m["mae"] == m["mae_moved"] == m["mae_censored"]
        assert m["rmse"] == pytest.approx(m["rmse_moved"]) == m["rmse_censored"]
        assert (m["n_moved"], m["n_censored"]) == (50, 0)


def test_held_rocks_are_scored_three_ways_each_under_its_own_name() -> None:
    y = np.array([5.0, 10.0, 15.0, 20.0, 20.0])
    held = np.array([False, False, False, True, True])
    mean = np.array([6.0, 9.0, 15.0, 30.0, 18.0])  # a held rock above its bound, one 2 N below
    m = regression_metrics(y, mean, np.ones(5), held)
    # moved rocks only: errors -1, 1, 0 around a mean target of 10
    assert m["n_moved"] == 3
    assert m["r2_moved"] == pytest.approx(1 - 2 / 50)
    assert m["mae_moved"] == pytest.approx(2 / 3)
    assert m["rmse_moved"] == pytest.approx(math.sqrt(2 / 3))
    # every row, the bound as the target: the held rock predicted at 30 N errs by 10 N
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    assert m["r2_all"] == pytest.approx(1 - (1 + 1 + 0 + 100 + 4) / ss_tot)
    # censoring-aware: above the bound is no error, 2 N below it is 2 N
    assert m["r2_censored"] == pytest.approx(1 - (1 + 1 + 0 + 0 + 4) / ss_tot)
    assert m["mae_censored"] == pytest.approx(4 / 5)
    assert m["rmse_censored"] == pytest.approx(math.sqrt(6 / 5))
    assert (m["r2"], m["mae"], m["rmse"]) == (m["r2_censored"], m["mae_censored"], m["rmse_censored"])
    assert m["n_censored"] == 2


def test_metrics_of_moved_rocks_without_enough_of_them_say_why() -> None:
    y = np.array([5.0, 20.0, 21.0])
    mean = np.array([6.0, 25.0, 30.0])
    one = np.array([False, True, True])
    m = regression_metrics(y, mean, np.ones(3), one)
    assert math.isnan(m["r2_moved"])
    assert m["mae_moved"] == pytest.approx(1.0)
    assert math.isfinite(m["r2_all"])
    reasons = metric_reasons(m, y, mean, one)
    assert reasons["r2_moved"] == "1 test row(s) whose rock moved; R2 needs at least 2"
    none = np.ones(3, dtype=bool)
    m = regression_metrics(y, mean, np.ones(3), none)
    reasons = metric_reasons(m, y, mean, none)
    assert m["n_moved"] == 0
    assert reasons["mae_moved"] == "no test row whose rock moved (all 3 held: lower bounds only)"
    assert reasons["rmse_moved"] == reasons["mae_moved"]
    assert "R2 needs at least 2" in reasons["r2_moved"]
    assert "lower bounds" in reasons["r2_censored"]
    assert "r2_all" not in reasons  # the ordinary formula takes the bounds as targets
