"""The model quality section: the model refitted on the training side of each split of the selected
runs' dataset and scored on the test side, with the analysis layer's split, fit, prediction and
metrics (:func:`~workbench.analysis.split_indices`, :func:`~workbench.analysis.evaluate.predict_split`,
:func:`~workbench.analysis.regression_metrics`, :func:`~workbench.analysis.decision_metrics`), so its
numbers are those ``workbench fit`` stores in the model file."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from workbench.analysis import (
    Z95,
    FitConfig,
    PushabilityModel,
    decision_metrics,
    matrices,
    p_pushable,
    regression_metrics,
    split_indices,
)
from workbench.analysis.evaluate import SplitPrediction, predict_split
from workbench.core import AnalysisError
from workbench.report.context import DataTable, Section, format_number
from workbench.report.sections import NO_MODEL

if TYPE_CHECKING:
    import pyarrow as pa

__all__ = ["QualityInputs", "calibration_bins", "quality_section", "wilson_interval"]

_NOT_REPRODUCIBLE = (
    "the model's push config does not reproduce its push hash; refit the model with this workbench"
)
_PREDICTION_COLUMNS = (
    "split", "run_id", "frame_index", "f_max_n", "f_pred_n", "f_std_n", "lo95_n", "hi95_n", "residual_n",
    "p_pushable", "held",
)


@dataclass(frozen=True)
class QualityInputs:
    """What the section refits on: the model's fit config and its dataset rebuilt on the selected
    runs (``table``: :func:`~workbench.analysis.build_dataset`'s table; ``n_runs``: its runs)."""

    fit: FitConfig
    table: pa.Table
    n_runs: int


@dataclass
class _Tables:
    predictions: list[dict[str, Any]]
    metrics: list[dict[str, Any]]
    confusion: list[dict[str, Any]]
    calibration: list[dict[str, Any]]


METRIC_NAMES: Final = ("n_moved", "r2_moved", "mae_moved", "rmse_moved", "r2_all", "n_censored",
                        "r2_censored", "mae_censored", "rmse_censored")
"""The metrics the table shows under their own names (the unqualified r2, mae, rmse of the model file
are the censored ones)."""

METRIC_DEFINITIONS: Final = (
    "Metrics: r2_moved, mae_moved, rmse_moved are the ordinary formulas over the n_moved test frames "
    "whose rock moved (what another study computes); r2_all is the ordinary R2 over every test frame "
    "with a held rock's bound taken as its target (very negative when the model predicts a held rock's "
    "need far above the arm's limit, which is right for a held rock); r2_censored, mae_censored, "
    "rmse_censored are censoring-aware over every frame (a held rock predicted at or above its bound "
    "has no error, one below it errs by the shortfall), n_censored the held frames. The model file's "
    "unqualified r2, mae, rmse are the censored ones. With no held rock in a test set all R2 agree."
)


def quality_section(
    model: PushabilityModel | None,
    inputs: QualityInputs | None,
    *,
    delta_n: float,
    calibration_bins: int,
    calibration_min_n: int = 20,
    model_problem: str | None = None,
) -> Section:
    """Predicted vs actual f_max, the recomputed metrics next to the model file's, the confusion
    matrix at ``delta_n`` and the calibration of P(pushable): ``calibration_bins`` equal-width bins,
    neighbours merged until each holds ``calibration_min_n`` frames (see :func:`calibration_bins`).

    ``model`` None: no model (``model_problem``: why the model file could not be used); ``inputs``
    None: the model's configs do not reproduce its push hash, so its dataset cannot be rebuilt."""
    if model is None:
        return Section("quality", "Model quality.", missing=model_problem or NO_MODEL)
    if inputs is None:
        return Section("quality", "Model quality.", missing=_NOT_REPRODUCIBLE)
    fit = inputs.fit
    data = matrices(inputs.table, fit.features, fit.target)
    kept_run = np.asarray(inputs.table.column("run_id").to_pylist(), dtype=object)[data.kept]
    kept_frame = np.asarray(inputs.table.column("frame_index").to_pylist())[data.kept]
    stored: Mapping[str, Mapping[str, Any]] = model.metrics.get("splits") or {}
    out = _Tables([], [], [], [])
    notes = []
    for split in ("run", "random"):
        if split not in stored:
            notes.append(f"The model file holds no {split} split.")
            continue
        try:
            train, test = split_indices(split, data.groups, fit.test_size, fit.seed)
        except AnalysisError as err:
            notes.append(f"The {split} split cannot be recomputed on the selected runs: {err}")
            continue
        pred = predict_split(data, fit, train, test)
        _add_split(out, split, pred, stored[split], (kept_run, kept_frame), model.p_min, delta_n,
                   (calibration_bins, calibration_min_n))
    if not out.predictions:
        why = "neither split can be computed: " + " ".join(notes)
        return Section("quality", "Model quality.", missing=why)
    caption = (
        f"Model {model.model_id} ({model.estimator}) refitted on the training side of each split "
        f"of the "
        f"{inputs.n_runs} selected runs with labels and pushes ({data.x.shape[0]} frames; fit "
        f"config seed "
        f"{fit.seed}, test share {format_number(fit.test_size)}) and scored on the test side: predicted vs "
        "actual f_max with 95 % predictive intervals, residuals, the confusion matrix at δ = "
        f"{delta_n:g} N (pushable: the rock moved and f_max ≤ δ; predicted pushable: P(pushable) ≥ "
        f"{format_number(model.p_min)}) and "
        f"the calibration of P(pushable): {calibration_bins} equal-width bins, neighbours merged "
        f"until each holds at least {calibration_min_n} frames (the bars under it: frames per bin; "
        "error bars: 95 % Wilson intervals of the observed share). The run split keeps every run on one "
        "side; "
        "the random split shuffles frames (runs leak across). 'model_file' lists the metrics stored "
        "at fit time. A rock that held gives a lower bound of the force it needs (the arm's peak): "
        "its prediction (the force the push needs) errs only when below that bound, and the figure "
        "draws it as an open triangle, at the top edge when it is beyond the axis."
    )
    return Section(
        "quality",
        caption,
        (
            DataTable.from_records("metrics", ("split", "metric", "recomputed", "model_file"), out.metrics),
            DataTable.from_records("confusion", ("split", "actual", "predicted", "n"), out.confusion),
            DataTable.from_records(
                "calibration",
                ("split", "bin_lo", "bin_hi", "n", "n_pushable", "mean_p", "observed_pushable", "ci95_lo",
                 "ci95_hi"),
                out.calibration,
            ),
            DataTable.from_records("predictions", _PREDICTION_COLUMNS, out.predictions),
        ),
        notes=(METRIC_DEFINITIONS, *notes),
        facts={"delta_n": delta_n},
    )


def _add_split(
    out: _Tables,
    split: str,
    pred: SplitPrediction,
    stored: Mapping[str, Any],
    kept: tuple[np.ndarray, np.ndarray],
    p_min: float,
    delta_n: float,
    bins: tuple[int, int],
) -> None:
    """The rows of one split's predictions, metrics, confusion matrix and calibration bins (``kept``:
    the run id and frame index of each row of the matrices)."""
    kept_run, kept_frame = kept
    y, mean, std, held = pred.y, pred.mean, pred.std, pred.censored
    p = p_pushable(mean, std, delta_n)
    actual = (y <= delta_n) & ~held  # a rock that held is not pushable, whatever peak the arm reached
    predicted = p >= p_min
    for i, j in enumerate(pred.test):
        out.predictions.append(
            {
                "split": split,
                "run_id": kept_run[j],
                "frame_index": int(kept_frame[j]),
                "f_max_n": float(y[i]),
                "f_pred_n": float(mean[i]),
                "f_std_n": float(std[i]),
                "lo95_n": float(mean[i] - Z95 * std[i]),
                "hi95_n": float(mean[i] + Z95 * std[i]),
                "residual_n": float(max(y[i] - mean[i], 0.0) if held[i] else y[i] - mean[i]),
                "p_pushable": float(p[i]),
                "held": bool(held[i]),
            }
        )
    reg = regression_metrics(y, mean, std, held)
    recomputed = {
        "n_test": float(y.size),
        **{k: reg[k] for k in METRIC_NAMES},
        "coverage_68": reg["coverage_68"],
        "coverage_95": reg["coverage_95"],
        "accuracy": decision_metrics(y, p, delta_n, p_min, held)["accuracy"],
    }
    for name, value in recomputed.items():
        file_value = stored.get(name)
        out.metrics.append(
            {
                "split": split,
                "metric": name,
                "recomputed": value,
                "model_file": None if file_value is None else float(file_value),
            }
        )
    for a_name, a in (("pushable", actual), ("not_pushable", ~actual)):
        for p_name, q in (("pushable", predicted), ("not_pushable", ~predicted)):
            n = int(np.sum(a & q))
            out.confusion.append({"split": split, "actual": a_name, "predicted": p_name, "n": n})
    for lo, hi in calibration_bins(p, *bins):
        m = (p >= lo) & ((p < hi) | (hi >= 1.0))
        k, n = int(actual[m].sum()), int(m.sum())
        ci = wilson_interval(k, n)
        out.calibration.append(
            {
                "split": split,
                "bin_lo": lo,
                "bin_hi": hi,
                "n": n,
                "n_pushable": k,
                "mean_p": float(p[m].mean()) if n else None,
                "observed_pushable": k / n if n else None,
                "ci95_lo": ci[0] if n else None,
                "ci95_hi": ci[1] if n else None,
            }
        )


def calibration_bins(p: np.ndarray, bins: int, min_n: int) -> list[tuple[float, float]]:
    """Bins ``[lo, hi)`` (the last one closed) of the probabilities ``p`` (n,): ``bins`` of equal
    width on [0, 1], each merged with the next until it holds at least ``min_n`` values (a short
    last one joins the one before), so no point of the curve stands on a handful of frames."""
    edges = np.linspace(0.0, 1.0, bins + 1)
    which = np.clip(np.digitize(p, edges[1:-1]), 0, bins - 1)
    counts = np.bincount(which, minlength=bins)
    merged: list[list[int]] = []
    start, acc = 0, 0
    for b in range(bins):
        acc += int(counts[b])
        if acc >= min_n:
            merged.append([start, b])
            start, acc = b + 1, 0
    if start < bins:
        if merged:
            merged[-1][1] = bins - 1
        else:
            merged.append([start, bins - 1])
    return [(float(edges[a]), float(edges[b + 1])) for a, b in merged]


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a share ``k / n`` (``z``: 1.96 for 95 %); (0, 1) for n = 0."""
    if n == 0:
        return 0.0, 1.0
    share = k / n
    denom = 1.0 + z * z / n
    centre = (share + z * z / (2 * n)) / denom
    half = z * math.sqrt(share * (1 - share) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)
