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
