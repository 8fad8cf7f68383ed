"""Metrics: regression errors, interval coverage and the pushable decision at delta."""

from __future__ import annotations

import math

import numpy as np
import pytest

from workbench.analysis import Z68, Z95, decision_metrics, p_pushable, regression_metrics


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
