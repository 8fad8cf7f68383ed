"""How commands print the results of ``app`` use cases: JSON documents, tables of rows, and the text
of ingest status lines, ``info``, ``fit``, ``report`` and ``demo``.

Printing only: every value shown comes from the result objects (their counts, rules and documents
live in :mod:`workbench.app`). Heavy modules are imported inside the functions.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from workbench.cli.cmdline import echo
from workbench.cli.common import format_table

if TYPE_CHECKING:
    from workbench.app.info import BagInfo
    from workbench.app.ingest import IngestResult
    from workbench.app.model import EvaluateResult, FitResult
    from workbench.app.perception import FeatureRunResult
    from workbench.app.report import ReportResult
    from workbench.app.simulate import DemoResult

__all__ = ["bag_text", "demo_text", "echo_json", "evaluate_text", "feature_line", "fit_text", "format_rows",
           "report_text", "status_line"]

_STATUS_LABELS = {"ingested": "ok", "exists": "exists", "damaged": "DAMAGED", "failed": "FAILED"}
_DEMO_METRICS = ("r2", "mae", "rmse", "coverage_68", "coverage_95", "accuracy", "f1")


def echo_json(doc: object, indent: int | None = 2) -> None:
    """Print ``doc`` as one JSON document."""
    echo(json.dumps(doc, indent=indent))


def format_rows(rows: Sequence[Mapping[str, Any]], fmt: str = "table") -> str:
    """Rows (dicts with the same keys) as :func:`~workbench.cli.common.format_table` renders a table."""
    import pyarrow as pa

    return format_table(pa.Table.from_pylist(list(rows)), fmt)


def status_line(res: IngestResult) -> str:
    """One input's line of ``workbench ingest``: status, path, run id, counts, warnings."""
    label = _STATUS_LABELS[res.status]
    if res.status == "failed":
        return f"{label:8} {res.message}"
    counts = f"frames={res.n_frames} wrench={res.n_wrench}"
    if res.n_obstacles is not None:
        counts += f" obstacles={res.n_obstacles}"
    if res.n_pushes is not None:
        counts += f" pushes={res.n_pushes}"
    read = f"read={res.n_read}" + (f"/{res.n_announced}" if res.n_announced is not None else "")
    head = f"{label:8} {res.path}  run={res.run_id}"
    if res.status == "exists":
        return f"{head}  {res.message}"
    tail = f"  {counts} {read} ({res.seconds:.1f} s)"
    if res.warnings:
        tail += "\n         warning: " + "\n         warning: ".join(res.warnings)
    return head + tail


def feature_line(r: FeatureRunResult) -> str:
    """One run's line of ``workbench features``."""
    return (f"{r.status:8} {r.run_id}  frames={r.n_frames} obstacles={r.n_obstacles} "
            f"({r.seconds:.1f} s) {r.message}")


def bag_text(bi: BagInfo) -> str:
    """One bag as ``workbench info`` prints it (like ``rosbag info``), ending in a blank line."""
    s = bi.summary
    announced = f" (announced {s.n_announced})" if s.n_announced is not None else ""
    lines = [
        f"path:        {s.path}",
        f"format:      {s.format} (storage {s.storage}, compression {s.compression})",
        f"size:        {s.size_bytes:,} bytes in {len(s.files)} file(s)",
        f"duration:    {bi.duration_s:.3f} s",
        f"start:       {_time_text(bi.start_utc, s.start_ns)}",
        f"end:         {_time_text(bi.end_utc, s.end_ns)}",
        f"messages:    {bi.n_messages}{announced}",
        f"health:      {bi.health}",
    ]
    lines += [f"  warning: {w}" for w in bi.warnings]
    lines.append("topics:")
    width = max((len(t.topic) for t in bi.topics), default=0)
    twidth = max((len(t.msgtype) for t in bi.topics), default=0)
    for t in bi.topics:
        rate = f"{t.rate_hz:8.2f} Hz" if t.rate_hz is not None else " " * 11
        note = "" if t.decodable else f"  (not decodable: {t.note})"
        conns = f"  {t.n_connections} connections" if t.n_connections > 1 else ""
        lines.append(f"  {t.topic:{width}}  {t.msgtype:{twidth}}  {t.n_messages:8d} msgs {rate}{conns}{note}")
    return "\n".join(lines) + "\n"


def _time_text(utc: str | None, time_ns: int | None) -> str:
    """``2023-11-14T22:13:20.000000000Z (1700000000000000000 ns)``, or ``-`` for a bag without times."""
    return "-" if utc is None or time_ns is None else f"{utc} ({time_ns} ns)"


def _num(value: float, fmt: str, unit: str = "") -> str:
    """``value`` in ``fmt`` followed by ``unit``, or ``n/a`` when it is not a finite number (why: in
    the fit's warnings)."""
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        return "n/a"
    return f"{value:{fmt}}" + (f" {unit}" if unit else "")


def _metrics_text(m: Mapping[str, float]) -> str:
    return (f"R2 {_num(m['r2'], '.3f')}  MAE {_num(m['mae'], '.2f', 'N')}  "
            f"RMSE {_num(m['rmse'], '.2f', 'N')}  "
            f"coverage 68/95 {_num(m['coverage_68'], '.2f')}/{_num(m['coverage_95'], '.2f')}  "
            f"accuracy {_num(m['accuracy'], '.2f')}  F1 {_num(m['f1'], '.2f')}")


def _named_metrics_text(m: Mapping[str, float]) -> str:
    """The metrics under their own names (README, "Metrics under their own names")."""
    if "n_moved" not in m:
        return ""
    return (f"moved rocks ({_num(m['n_moved'], '.0f')} frames): R2 {_num(m['r2_moved'], '.3f')}  "
            f"MAE {_num(m['mae_moved'], '.2f', 'N')}  RMSE {_num(m['rmse_moved'], '.2f', 'N')};  "
            f"every frame: R2 {_num(m['r2_all'], '.3f')};  censored ({_num(m['n_censored'], '.0f')} "
            f"held): R2 {_num(m['r2_censored'], '.3f')}  MAE {_num(m['mae_censored'], '.2f', 'N')}")


def fit_text(res: FitResult) -> str:
    """The evaluation of ``workbench fit``: both splits, the CV, the coefficients, the model file.
    Metrics that are not available print as ``n/a``; the reasons, with every other warning, are the
    result's ``warnings`` (the command prints them on standard error)."""
    ev = res.evaluation
    lines = [f"{ev.estimator} on {ev.n_rows} frames of {ev.n_runs} runs ({ev.n_dropped_rows} rows with NaN "
             "features left out)"]
    for kind, s in ev.splits.items():
        lines.append(f"  {kind:6} split: train {s.n_train} / test {s.n_test} rows, shared runs "
                     f"{s.shared_runs}; {_metrics_text(s.metrics)}")
        if named := _named_metrics_text(s.metrics):
            lines.append(f"           {named}")
    if ev.cv is not None:
        cv = ev.cv
        r2 = _num(cv.mean["r2"], ".3f")
        n_r2 = cv.n_defined.get("r2", len(cv.folds))
        spread = (f" +- {_num(cv.std['r2'], '.3f')}" if n_r2 == len(cv.folds)
                  else f" (in {n_r2} of {len(cv.folds)} folds)" if n_r2 else "")
        mae = _num(cv.mean["mae"], ".2f", "N")
        lines.append(f"  grouped {len(cv.folds)}-fold CV: R2 {r2}{spread}, MAE {mae}")
        if cv.pooled:
            lines.append(f"    pooled out-of-fold: {_metrics_text(cv.pooled)}")
            if named := _named_metrics_text(cv.pooled):
                lines.append(f"    pooled out-of-fold: {named}")
    for name, c in ev.coefficients.items():
        lines.append(f"  {name:12} {c.coef:+9.3f} +- {c.std:.3f} N/sd   ({c.coef_original:+.4g} +- "
                     f"{c.std_original:.3g} N per unit)   VIF {c.vif:.3g}")
    lines.append(f"model {res.model.model_id} written to {res.path}")
    return "\n".join(lines)


def report_text(result: ReportResult) -> str:
    """What ``workbench report`` made: counts, the sections without data, the files to open."""
    ctx, files = result.context, result.files
    missing = [s for s in ctx.sections if s.missing]
    lines = [f"Report of {ctx.n_runs} runs, {ctx.n_frames} frames in {result.seconds:.1f} s: "
             f"{len(files.figures) // 2} figures, {len(files.data)} CSV files, {len(missing)} section(s) "
             "without data"]
    lines += [f"  {s.number}. {s.title}: {s.missing}" for s in missing]
    if files.pdf is not None:
        lines.append(f"PDF: {files.pdf} ({files.n_pages} pages)")
    lines.append(f"Open: {files.main}")
    return "\n".join(lines)


def _coefficient_line(coefs: Mapping[str, Any]) -> str:
    return "Standardised coefficients (N per std of the feature): " + ", ".join(
        f"{name} {c['coef']:+.2f}±{c['std']:.2f}" for name, c in coefs.items() if isinstance(c, dict)
        and isinstance(c.get("coef"), float))


def demo_text(res: DemoResult) -> str:
    """The demo's closing summary: the runs, the model's metrics and coefficients, times, files."""
    from workbench.app.model import collinearity_note

    m = res.metrics
    lines = ["\nRuns in the store:", format_rows(res.summary),
             f"\nModel ({m.get('split')} split, {m.get('n_train')} train / {m.get('n_test')} test frames): "
             + ", ".join(f"{k} {m[k]:.3g}" for k in _DEMO_METRICS if isinstance(m.get(k), float))]
    coefs = m.get("coefficients", {})
    if coefs:
        lines.append(_coefficient_line(coefs))
        note = collinearity_note(coefs)
        if note:
            lines.append(note.strip())
    lines += [f"Model file: {res.model}",
              "\nStage times: " + ", ".join(f"{k} {v:.1f} s" for k, v in res.stage_s.items()),
              f"Store: {res.store}  (try: workbench query \"SELECT * FROM runs\" --store {res.store})"]
    if res.report is not None:
        lines.append(f"Report: open {res.report}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------- evaluate

_PER_RUN_COLUMNS = ("run_id", "terrain", "rock", "outcome", "f_max_n", "f_pred_n", "f_std_n", "error_n",
                    "p_pushable", "n_frames")


def _run_metrics_text(r: Mapping[str, float]) -> str:
    return (f"R2 moved {_num(r['r2_moved'], '.3f')}  MAE moved {_num(r['mae_moved'], '.2f', 'N')}  "
            f"RMSE moved {_num(r['rmse_moved'], '.2f', 'N')};  R2 censored {_num(r['r2_censored'], '.3f')}  "
            f"MAE censored {_num(r['mae_censored'], '.2f', 'N')};  accuracy {_num(r['accuracy'], '.2f')}")


def evaluate_text(res: EvaluateResult) -> str:
    """What ``workbench evaluate`` measured: one row per run (median prediction against f_max), then
    every frame's metrics under their own names, the per-run metrics, the model file's in-campaign
    figures to compare with, and where the evaluation was recorded."""
    m, r = res.metrics, res.run_metrics
    fitted = f"fitted on {res.model_store}" if res.model_store is not None else f"file {res.model_path}"
    rows = [{k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items() if k in _PER_RUN_COLUMNS}
            for row in res.per_run]
    lines = [format_rows(rows), "",
             f"{res.model.estimator} model {res.model.model_id} ({fitted}) on {res.n_rows} frames of "
             f"{res.dataset.n_runs} runs of {res.store}",
             f"  every frame: {_metrics_text(m)}",
             f"               {_named_metrics_text(m)}",
             f"  per run (its frames' median prediction; {_num(r['n_moved'], '.0f')} moved, "
             f"{_num(r['n_censored'], '.0f')} held): {_run_metrics_text(r)}"]
    for name, ref in res.in_campaign.items():
        shown = [("R2 moved", "r2_moved", ".3f", ""), ("MAE moved", "mae_moved", ".2f", "N"),
                 ("R2 censored", "r2_censored", ".3f", ""), ("coverage 95", "coverage_95", ".2f", ""),
                 ("accuracy", "accuracy", ".2f", "")]
        text = "  ".join(f"{label} {_num(ref.get(k, math.nan), fmt, unit)}" for label, k, fmt, unit in shown)
        lines.append(f"  in campaign ({name.replace('_', ' ')}, from the model file): {text}")
    for key, why in res.unavailable.items():
        if key in ("r2_moved", "r2_censored", "r2_all", "mae_moved"):
            lines.append(f"  {key} n/a: {why}")
    if res.computed_features:
        lines.append(f"  features under {res.model.features_hash} computed first for "
                     f"{len(res.computed_features)} run(s)")
    lines.append(f"recorded in the evaluations table of {res.store} (the report's Generalisation section; "
                 "'workbench query \"SELECT * FROM evaluations\"')")
    return "\n".join(lines)
