"""Evaluation metrics: regression on f_max, calibration of the predictive intervals, and the
pushable decision at the force limit delta."""

from __future__ import annotations

import math
from typing import Final

import numpy as np
import numpy.typing as npt

__all__ = ["Z68", "Z95", "decision_metrics", "p_pushable", "regression_metrics"]

FloatArray = npt.NDArray[np.float64]

Z68: Final = 0.994457883209753
"""Half-width in standard deviations of the central 68 % interval of a normal distribution."""
Z95: Final = 1.959963984540054
"""Half-width in standard deviations of the central 95 % interval."""


def p_pushable(mean: npt.ArrayLike, std: npt.ArrayLike, delta_n: float) -> FloatArray:
    """P(f_max <= delta_n) under N(mean, std^2), elementwise (std 0 gives 0 or 1)."""
    from scipy.special import ndtr

    mu = np.asarray(mean, dtype=np.float64)
    sd = np.asarray(std, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (delta_n - mu) / sd
    z = np.where(sd > 0, z, np.where(mu <= delta_n, np.inf, -np.inf))
    return np.asarray(ndtr(z), dtype=np.float64)


def regression_metrics(y: npt.ArrayLike, mean: npt.ArrayLike, std: npt.ArrayLike,
                       censored: npt.ArrayLike | None = None) -> dict[str, float]:
    """R2, MAE, RMSE (N) and the share of ``y`` inside the 68 % and 95 % predictive intervals.

    ``censored`` (n,) marks rows whose ``y`` is a lower bound (the rock held at that force): a
    prediction at or above the bound has no error there, one below it errs by the shortfall, and its
    interval covers the row when its upper end reaches the bound. Also ``mean_std_n`` (average
    predictive standard deviation), ``n`` and ``n_censored``. R2 is NaN for fewer than two rows or a
    constant ``y``.
    """
    yt = np.asarray(y, dtype=np.float64)
    mu = np.asarray(mean, dtype=np.float64)
    sd = np.asarray(std, dtype=np.float64)
    cens = np.zeros(yt.size, dtype=bool) if censored is None else np.asarray(censored, dtype=bool)
    n = yt.size
    if n == 0:
        nan = math.nan
        return {"n": 0, "n_censored": 0, "r2": nan, "mae": nan, "rmse": nan, "coverage_68": nan,
                "coverage_95": nan, "mean_std_n": nan}
    err = yt - mu
    err[cens] = np.maximum(err[cens], 0.0)
    ss_res = float(np.sum(err * err))
    ss_tot = float(np.sum((yt - yt.mean()) ** 2))
    r2 = 1.0 - ss_res / ss_tot if n > 1 and ss_tot > 0 else math.nan
    absz = np.abs(err)
    return {
        "n": n,
        "n_censored": int(cens.sum()),
        "r2": r2,
        "mae": float(np.mean(absz)),
        "rmse": math.sqrt(ss_res / n),
        "coverage_68": float(np.mean(absz <= Z68 * sd)),
        "coverage_95": float(np.mean(absz <= Z95 * sd)),
        "mean_std_n": float(np.mean(sd)),
    }


def decision_metrics(y: npt.ArrayLike, p: npt.ArrayLike, delta_n: float, p_min: float,
                     censored: npt.ArrayLike | None = None) -> dict[str, float]:
    """Accuracy, precision, recall and F1 of "pushable" (the positive class): truly pushable when
    ``y <= delta_n`` and the row is not ``censored`` (a rock that held is not pushable, whatever peak
    the arm reached), predicted pushable when ``p >= p_min``. Precision/recall/F1 are 0 when their
    denominator is (no predicted or no true positives)."""
    truth = np.asarray(y, dtype=np.float64) <= delta_n
    if censored is not None:
        truth &= ~np.asarray(censored, dtype=bool)
    pred = np.asarray(p, dtype=np.float64) >= p_min
    n = truth.size
    tp = int(np.sum(truth & pred))
    fp = int(np.sum(~truth & pred))
    fn = int(np.sum(truth & ~pred))
    tn = n - tp - fp - fn
    precision = tp / (tp + fp) if tp + fp else 0.0
    recall = tp / (tp + fn) if tp + fn else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return {
        "accuracy": (tp + tn) / n if n else math.nan,
        "precision": precision,
        "recall": recall,
        "f1": f1,
        "n_pushable": int(truth.sum()),
        "n_predicted_pushable": int(pred.sum()),
    }
