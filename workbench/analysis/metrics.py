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
    """Regression errors (N) and the share of ``y`` inside the 68 % and 95 % predictive intervals,
    under the names of what each one counts.

    ``censored`` (n,) marks rows whose ``y`` is a lower bound: the rock held, so it needs at least
    the peak the arm reached. The metrics, with ``err = y - mean``:

    * ``r2_moved``, ``mae_moved``, ``rmse_moved`` over the ``n_moved`` rows whose rock moved (not
      censored): the ordinary R2 (``1 - sum(err^2) / sum((y - mean(y))^2)`` over those rows), mean
      absolute error and root mean square error, as any other study would compute them.
    * ``r2_all``: the ordinary R2 formula over every row, a censored row's bound taken as its target
      (a held rock predicted above its bound counts as an error).
    * ``r2_censored``, ``mae_censored``, ``rmse_censored``: censoring-aware, over every row: a
      censored row predicted at or above its bound has no error, one predicted below it errs by the
      shortfall (``max(err, 0)``); the exact rows err as usual. ``r2_censored`` divides by the
      spread of every row's ``y`` (bounds included) and needs at least two exact rows.
    * ``r2``, ``mae``, ``rmse``: the censoring-aware ones again (``r2_censored`` ...), under the
      names they have always had.
    * ``coverage_68``, ``coverage_95``: share of rows inside the central interval, censoring-aware
      (a censored row is inside when the interval's upper end reaches its bound); ``mean_std_n``:
      the average predictive standard deviation; ``n``, ``n_moved``, ``n_censored``: row counts.

    With no censored row every R2 is the same number (and ``mae_moved`` is ``mae``). An R2 is NaN
    where it would not be a number a person can read: fewer than two rows, fewer than two exact
    (not censored) targets for ``r2_censored``, a constant ``y`` (one run's frames share its f_max)
    or below :data:`R2_FLOOR`; ``mae_moved`` and ``rmse_moved`` are NaN without a moved row.
    :func:`metric_reasons` says why.
    """
    yt = np.asarray(y, dtype=np.float64)
    mu = np.asarray(mean, dtype=np.float64)
    sd = np.asarray(std, dtype=np.float64)
    cens = _censored(censored, yt.size)
    n = yt.size
    n_cens = int(cens.sum())
    nan = math.nan
    if n == 0:
        return {"n": 0, "n_moved": 0, "n_censored": 0, "r2": nan, "mae": nan, "rmse": nan,
                **dict.fromkeys(_NAMED, nan), "coverage_68": nan, "coverage_95": nan, "mean_std_n": nan}
    err = _errors(yt, mu, cens)
    absz = np.abs(err)
    r2_c = _r2(yt, err, cens)[0]
    mae_c = float(np.mean(absz))
    rmse_c = math.sqrt(float(np.sum(err * err)) / n)
    moved = ~cens
    plain = yt - mu
    em = plain[moved]
    return {
        "n": n,
        "n_moved": n - n_cens,
        "n_censored": n_cens,
        "r2": r2_c,
        "mae": mae_c,
        "rmse": rmse_c,
        "r2_moved": _r2(yt[moved], em, np.zeros(em.size, dtype=bool), _MOVED)[0],
        "mae_moved": float(np.mean(np.abs(em))) if em.size else nan,
        "rmse_moved": math.sqrt(float(np.mean(em * em))) if em.size else nan,
        "r2_all": _r2(yt, plain, np.zeros(n, dtype=bool))[0],
        "r2_censored": r2_c,
        "mae_censored": mae_c,
        "rmse_censored": rmse_c,
        "coverage_68": float(np.mean(absz <= Z68 * sd)),
        "coverage_95": float(np.mean(absz <= Z95 * sd)),
        "mean_std_n": float(np.mean(sd)),
    }


_NAMED: Final = ("r2_moved", "mae_moved", "rmse_moved", "r2_all", "r2_censored", "mae_censored",
                 "rmse_censored")
"""The metrics of :func:`regression_metrics` named after what they count (``r2``, ``mae`` and
``rmse`` are the ``*_censored`` ones)."""
_MOVED: Final = "test row(s) whose rock moved"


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
        elif key in ("r2", "r2_censored"):
            out[key] = _r2(yt, _errors(yt, mu, cens), cens)[1] or "not a finite number"
        elif key == "r2_moved":
            moved = ~cens
            out[key] = _r2(yt[moved], yt[moved] - mu[moved], np.zeros(int(moved.sum()), dtype=bool),
                           _MOVED)[1] or "not a finite number"
        elif key == "r2_all":
            out[key] = _r2(yt, yt - mu, np.zeros(yt.size, dtype=bool))[1] or "not a finite number"
        elif key in ("mae_moved", "rmse_moved") and not (~cens).any():
            out[key] = f"no test row whose rock moved (all {yt.size} held: lower bounds only)"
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


def _r2(yt: FloatArray, err: FloatArray, cens: npt.NDArray[np.bool_], rows: str = "test row(s)"
        ) -> tuple[float, str | None]:
    """R2 of errors ``err`` against targets ``yt`` (``cens``: which are bounds), or NaN and why it is
    not available (``rows`` names the rows in that reason)."""
    n = yt.size
    n_exact = n - int(cens.sum())
    if n < 2:
        return math.nan, f"{n} {rows}; R2 needs at least 2"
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
