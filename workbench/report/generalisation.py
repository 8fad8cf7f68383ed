"""The "Generalisation" section: models scored on this store's runs by ``workbench evaluate``.

A model fitted on one campaign and evaluated on another (here: this store's labelled runs) is the
test the in-campaign figures cannot be: the pipeline was tuned, and the model fitted, on the
campaign those come from. The app hands in the rows of the store's ``evaluations`` table (one per
model, the latest evaluation of it); the section sets each beside the model file's own figures (its
run split's test side and its pooled out-of-fold grouped CV) for the metrics under their own names,
with the gap in ``r2_moved``. Nothing here reads the store.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Final

from workbench.report.context import Cell, DataTable, Section, format_number

if TYPE_CHECKING:
    from workbench.report.figures import ReportFigure

__all__ = ["NO_EVALUATIONS", "generalisation_figures", "generalisation_section"]

NO_EVALUATIONS: Final = ("this store's runs have not been scored by 'workbench evaluate': fit a model on "
                         "another campaign and run 'workbench evaluate --store <this store> --model-store "
                         "<that store>'")
_SHOWN: Final = ("r2_moved", "mae_moved", "r2_censored", "mae_censored", "coverage_95", "accuracy")
"""The metrics the section compares, by their names in ``workbench fit --json``."""
_COLUMNS: Final = ("model_id", "figures", "r2_moved", "mae_moved_n", "r2_censored", "mae_censored_n",
                   "coverage_95", "accuracy", "r2_moved_gap")
"""Columns of the ``comparison`` table (at most 9: the PDF prints it; the counts are in ``evaluations``)."""
_REFERENCES: Final = (("run_split", "in campaign: run split (test side)"),
                      ("cv_pooled", "in campaign: pooled out-of-fold CV"))
_DEFINITIONS: Final = (
    "r2_moved, mae_moved: the ordinary R2 and mean absolute error over the frames whose rock moved; "
    "r2_censored, mae_censored: censoring-aware, over every frame (a held rock predicted at or above the "
    "peak it withstood has no error, one predicted below errs by the shortfall); coverage_95: share of "
    "frames inside the 95 % predictive interval (a held rock: when the interval reaches its bound); "
    "accuracy: the pushable decision against the true outcome. r2_moved_gap: this store's r2_moved "
    "minus the in-campaign figure.")


def _num(v: object) -> float:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else math.nan


def _cell(v: object) -> Cell:
    x = _num(v)
    return None if not math.isfinite(x) else x


def _doc(row: Mapping[str, Any]) -> dict[str, Any]:
    try:
        doc = json.loads(str(row.get("metrics_json") or "{}"))
    except ValueError:
        return {}
    return doc if isinstance(doc, dict) else {}


def _when(ns: object) -> str:
    return time.strftime("%Y-%m-%d %H:%M", time.localtime(_num(ns) / 1e9)) if math.isfinite(_num(ns)) else "?"


def generalisation_section(rows: Sequence[Mapping[str, Any]]) -> Section:
    """The section from the ``evaluations`` rows of the store (any order; the latest first is shown
    first). Tables: ``evaluations`` (one row per evaluated model: where it was fitted, when, counts,
    the metrics over every frame and per run) and ``comparison`` (per model: its in-campaign figures,
    then this store's, with the ``r2_moved`` gap)."""
    if not rows:
        return Section("generalisation", "How models fitted on other campaigns score on this store's runs.",
                       missing=NO_EVALUATIONS)
    ordered = sorted(rows, key=lambda r: -_num(r.get("evaluated_ns")))
    evals, comparison, notes = [], [], []
    for row in ordered:
        doc = _doc(row)
        model_id = str(row.get("model_id"))
        evals.append({"model_id": model_id, "fitted_on": str(row.get("model_store") or row.get("model_file")),
                      "evaluated": _when(row.get("evaluated_ns")), "estimator": row.get("estimator"),
                      "n_runs": row.get("n_runs"), "n_frames": row.get("n_rows"),
                      "n_shared_runs": row.get("n_shared_runs"), "r2_moved": _cell(row.get("r2_moved")),
                      "mae_moved_n": _cell(row.get("mae_moved_n")),
                      "r2_censored": _cell(row.get("r2_censored")),
                      "mae_censored_n": _cell(row.get("mae_censored_n")),
                      "coverage_95": _cell(row.get("coverage_95")), "accuracy": _cell(row.get("accuracy")),
                      "run_r2_moved": _cell(row.get("run_r2_moved")),
                      "run_mae_moved_n": _cell(row.get("run_mae_moved_n"))})
        here = _num(row.get("r2_moved"))
        found = doc.get("in_campaign")
        refs: dict[str, Any] = found if isinstance(found, dict) else {}
        for key, label in _REFERENCES:
            ref = refs.get(key)
            if isinstance(ref, dict):
                comparison.append(_comparison_row(model_id, label, ref, here))
        comparison.append(_comparison_row(model_id, "this store (evaluate)",
                                          {k: row.get(c) for k, c in _ROW_COLUMNS.items()}, None))
        if _num(row.get("n_shared_runs")) > 0:
            notes.append(f"Model {model_id}: {row.get('n_shared_runs')} of the {row.get('n_runs')} runs "
                         "scored were in its training data, so its figures here are partly in-sample.")
    latest = evals[0]
    caption = (f"{len(evals)} model(s) scored on this store's labelled runs with 'workbench evaluate' "
               f"(every run of the store, whatever the report's selection). The latest, {latest['model_id']} "
               f"(fitted on {latest['fitted_on']}), has r2_moved {format_number(latest['r2_moved'])} and "
               f"mae_moved {format_number(latest['mae_moved_n'])} N over {latest['n_frames']} frames of "
               f"{latest['n_runs']} runs, against its in-campaign figures below.")
    return Section("generalisation", caption,
                   tables=(DataTable.from_records("evaluations", tuple(evals[0]), evals),
                           DataTable.from_records("comparison", _COLUMNS, comparison)),
                   notes=(_DEFINITIONS, *notes),
                   facts={"n_evaluations": len(evals), "r2_moved": latest["r2_moved"]})


_ROW_COLUMNS: Final = {"r2_moved": "r2_moved", "mae_moved": "mae_moved_n", "r2_censored": "r2_censored",
                       "mae_censored": "mae_censored_n", "coverage_95": "coverage_95", "accuracy": "accuracy"}
"""Metric name -> its column of the ``evaluations`` table."""


def _comparison_row(model_id: str, label: str, m: Mapping[str, Any], here: float | None) -> dict[str, Cell]:
    """One row of the ``comparison`` table: ``m`` holds the metrics under their ``fit`` names;
    ``here``: this store's r2_moved, for the gap (None on this store's own row)."""
    out: dict[str, Cell] = {"model_id": model_id, "figures": label}
    for key in _SHOWN:
        out[_ROW_COLUMNS[key]] = _cell(m.get(key))
    gap = here - _num(m.get("r2_moved")) if here is not None else math.nan
    out["r2_moved_gap"] = gap if math.isfinite(gap) else None
    return out


def generalisation_figures(section: Section) -> list[ReportFigure]:
    """r2_moved and mae_moved of each evaluated model: its in-campaign figures beside this store's."""
    from matplotlib.figure import Figure

    from workbench.report.figures import ReportFigure
    from workbench.report.style import colour

    t = section.table("comparison")
    recs = t.records()
    models = list(dict.fromkeys(str(r["model_id"]) for r in recs))
    labels = list(dict.fromkeys(str(r["figures"]) for r in recs))
    fig = Figure(figsize=(9.0, 3.6), layout="constrained")
    axes = fig.subplots(1, 2)
    width = 0.8 / max(len(labels), 1)
    for ax, column, title in ((axes[0], "r2_moved", "R2 (moved rocks)"),
                              (axes[1], "mae_moved_n", "MAE (moved rocks, N)")):
        for j, label in enumerate(labels):
            values = [next((_num(r[column]) for r in recs if r["model_id"] == m and r["figures"] == label),
                           math.nan) for m in models]
            xs = [i + (j - (len(labels) - 1) / 2) * width for i in range(len(models))]
            ax.bar(xs, [0.0 if math.isnan(v) else v for v in values], width, color=colour(j), label=label)
            for x, v in zip(xs, values, strict=True):
                ax.annotate(format_number(v), (x, 0.0 if math.isnan(v) else v), ha="center", va="bottom",
                            fontsize=7, xytext=(0, 2), textcoords="offset points")
        ax.set_xticks(range(len(models)), [m[:8] for m in models])
        ax.set_xlabel("model")
        ax.set_title(title)
        ax.axhline(0.0, color="black", linewidth=0.8)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncols=len(labels))
    title = "In-campaign figures against this store's, per evaluated model"
    return [ReportFigure("generalisation", title, fig)]
