"""The model quality section: the model refitted on the training side of each split of the selected
runs' dataset and scored on the test side, with the analysis layer's split, fit, prediction and
metrics (:func:`~workbench.analysis.split_indices`, :func:`~workbench.analysis.evaluate.predict_split`,
:func:`~workbench.analysis.regression_metrics`, :func:`~workbench.analysis.decision_metrics`), so its
numbers are those ``workbench fit`` stores in the model file."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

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
from workbench.report.context import DataTable, Section
from workbench.report.sections import NO_MODEL

if TYPE_CHECKING:
    import pyarrow as pa

__all__ = ["QualityInputs", "quality_section"]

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


def quality_section(
    model: PushabilityModel | None,
    inputs: QualityInputs | None,
    *,
    delta_n: float,
    calibration_bins: int,
    model_problem: str | None = None,
) -> Section:
    """Predicted vs actual f_max, the recomputed metrics next to the model file's, the confusion
    matrix at ``delta_n`` and the calibration of P(pushable) in ``calibration_bins`` bins.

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
                   calibration_bins)
    if not out.predictions:
        why = "neither split can be computed: " + " ".join(notes)
        return Section("quality", "Model quality.", missing=why)
    caption = (
        f"Model {model.model_id} ({model.estimator}) refitted on the training side of each split "
        f"of the "
        f"{inputs.n_runs} selected runs with labels and pushes ({data.x.shape[0]} frames; fit "
        f"config seed "
        f"{fit.seed}, test share {fit.test_size}) and scored on the test side: predicted vs "
        "actual f_max with 95 % predictive intervals, residuals, the confusion matrix at δ = "
        f"{delta_n:g} N (pushable: the rock moved and f_max ≤ δ; predicted pushable: P(pushable) ≥ "
        f"{model.p_min:g}) and "
        "the calibration of P(pushable) in equal-width bins. The run split keeps every run on one "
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
                ("split", "bin_lo", "bin_hi", "n", "mean_p", "observed_pushable"),
                out.calibration,
            ),
            DataTable.from_records("predictions", _PREDICTION_COLUMNS, out.predictions),
        ),
        notes=tuple(notes),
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
    bins: int,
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
        "rmse": reg["rmse"],
        "mae": reg["mae"],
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
    edges = np.linspace(0.0, 1.0, bins + 1)
    which = np.clip(np.digitize(p, edges[1:-1]), 0, bins - 1)
    for b in range(bins):
        m = which == b
        out.calibration.append(
            {
                "split": split,
                "bin_lo": float(edges[b]),
                "bin_hi": float(edges[b + 1]),
                "n": int(m.sum()),
                "mean_p": float(p[m].mean()) if m.any() else None,
                "observed_pushable": float(actual[m].mean()) if m.any() else None,
            }
        )
