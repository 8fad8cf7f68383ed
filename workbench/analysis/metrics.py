"""Evaluation metrics: regression on f_max, calibration of the predictive intervals, and the
pushable decision at the force limit delta."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Final

import numpy as np
import numpy.typing as npt

__all__ = ["R2_FLOOR", "Z68", "Z95", "decision_metrics", "metric_reasons", "p_pushable", "regression_metrics"]

FloatArray = npt.NDArray[np.float64]

Z68: Final = 0.994457883209753
"""Half-width in standard deviations of the central 68 % interval of a normal distribution."""
Z95: Final = 1.959963984540054
"""Half-width in standard deviations of the central 95 % interval."""
R2_FLOOR: Final = -1000.0
"""An R2 below this is not reported: the errors are then over 30 times the spread of the targets,
which says the targets barely vary (one run's frames, rounding), not how good the model is."""
_CONSTANT_REL: Final = 1e-9
"""Targets whose spread is below this share of their magnitude are constant (summing equal values
leaves a rounding residue that would otherwise be divided by)."""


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
    predictive standard deviation), ``n`` and ``n_censored``. R2 is NaN where it would not be a
    number a person can read: fewer than two rows, fewer than two exact (not censored) targets, a
    constant ``y`` (one run's frames share its f_max) or below :data:`R2_FLOOR`;
    :func:`metric_reasons` says which.
    """
    yt = np.asarray(y, dtype=np.float64)
    mu = np.asarray(mean, dtype=np.float64)
    sd = np.asarray(std, dtype=np.float64)
    cens = _censored(censored, yt.size)
    n = yt.size
    if n == 0:
        nan = math.nan
        return {"n": 0, "n_censored": 0, "r2": nan, "mae": nan, "rmse": nan, "coverage_68": nan,
                "coverage_95": nan, "mean_std_n": nan}
    err = _errors(yt, mu, cens)
    ss_res = float(np.sum(err * err))
    absz = np.abs(err)
    return {
        "n": n,
        "n_censored": int(cens.sum()),
        "r2": _r2(yt, err, cens)[0],
        "mae": float(np.mean(absz)),
        "rmse": math.sqrt(ss_res / n),
        "coverage_68": float(np.mean(absz <= Z68 * sd)),
        "coverage_95": float(np.mean(absz <= Z95 * sd)),
        "mean_std_n": float(np.mean(sd)),
    }


def metric_reasons(metrics: Mapping[str, float], y: npt.ArrayLike, mean: npt.ArrayLike,
                   censored: npt.ArrayLike | None = None) -> dict[str, str]:
    """Why each metric of ``metrics`` (from :func:`regression_metrics` and :func:`decision_metrics`
    of the same ``y``, ``mean`` and ``censored``) that is not a finite number is not available, by
    metric name (empty when every one is)."""
    yt = np.asarray(y, dtype=np.float64)
    mu = np.asarray(mean, dtype=np.float64)
    cens = _censored(censored, yt.size)
    bad_pred = int(np.sum(~np.isfinite(mu)))
    out: dict[str, str] = {}
    for key, value in metrics.items():
        if math.isfinite(value):
            continue
        if yt.size == 0:
            out[key] = "no test rows"
        elif bad_pred:
            out[key] = f"{bad_pred} of {mu.size} predictions are not finite numbers"
        elif key == "r2":
            out[key] = _r2(yt, _errors(yt, mu, cens), cens)[1] or "not a finite number"
        else:
            out[key] = "not a finite number"
    return out


def _censored(censored: npt.ArrayLike | None, n: int) -> npt.NDArray[np.bool_]:
    return np.zeros(n, dtype=bool) if censored is None else np.asarray(censored, dtype=bool)


def _errors(yt: FloatArray, mu: FloatArray, cens: npt.NDArray[np.bool_]) -> FloatArray:
    """Target minus prediction; a bound (censored row) met by the prediction has no error."""
    err = yt - mu
    err[cens] = np.maximum(err[cens], 0.0)
    return err


def _r2(yt: FloatArray, err: FloatArray, cens: npt.NDArray[np.bool_]) -> tuple[float, str | None]:
    """R2 of errors ``err`` against targets ``yt``, or NaN and why it is not available."""
    n = yt.size
    n_exact = n - int(cens.sum())
    if n < 2:
        return math.nan, f"{n} test row(s); R2 needs at least 2"
    if n_exact < 2:
        return math.nan, (f"{n - n_exact} of {n} test rows are lower bounds (rocks that held): R2 needs "
                          "at least 2 exact targets (MAE and RMSE count only shortfalls below the bounds)")
    spread = float(np.std(yt))
    if spread <= _CONSTANT_REL * float(np.max(np.abs(yt))) or spread == 0.0:
        return math.nan, (f"the test targets do not vary (all {float(yt[0]):.4g} N: the frames of one run "
                          "share its f_max), so R2 measures nothing")
    ss_res = float(np.sum(err * err))
    r2 = 1.0 - ss_res / float(np.sum((yt - yt.mean()) ** 2))
    if not math.isfinite(r2) or r2 < R2_FLOOR:
        return math.nan, (f"R2 would be {r2:.3g}: the test targets barely vary (sd {spread:.3g} N) next to "
                          f"the errors (RMSE {math.sqrt(ss_res / n):.3g} N), so it measures nothing")
    return r2, None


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
