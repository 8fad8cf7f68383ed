"""Commands of the learning stage: ``push-events``, ``dataset``, ``fit``, ``predict``.

Each is parameters -> config -> an ``app`` use case -> printed result and exit status; the heavy
modules (scikit-learn, the analysis layer) are imported inside the commands. A run the stage failed
on is a ``SKIPPED <run> <reason>`` line on standard error (and in ``--json``'s ``skipped`` list), and
the command exits 3.
"""

from __future__ import annotations

import enum
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from workbench.cli.common import DEFAULT_STORE, StoreOpt, echo_err, format_table
from workbench.cli.skipped import echo_skipped, skipped_json, skipped_status

if TYPE_CHECKING:
    from workbench.app.model import FitResult

__all__ = ["register"]

DEFAULT_MODEL = Path("pushability-model.pkl")

ConfigOpt = Annotated[Path | None, typer.Option("--config", help="TOML config ([push], [dataset], [model]).")]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")]
RunsOpt = Annotated[list[str] | None, typer.Option("--runs", help="Run ids (repeatable or comma-separated).")]


class SplitChoice(enum.StrEnum):
    """Evaluation splits of ``workbench fit``."""

    run = "run"
    random = "random"


class DatasetFormatChoice(enum.StrEnum):
    """File formats of ``workbench dataset --out``."""

    parquet = "parquet"
    csv = "csv"
    json = "json"


def _ids(runs: list[str] | None) -> list[str]:
    return [r for item in runs or [] for r in item.split(",") if r]


def push_events(
    store: StoreOpt = DEFAULT_STORE,
    config: ConfigOpt = None,
    runs: RunsOpt = None,
    force: Annotated[bool, typer.Option("--force", help="Recompute runs already done with this config.")]
    = False,
    json_out: JsonOpt = False,
) -> int:
    """Detect the pushes in stored runs' force streams (tare, onset, f_max, plateau, outcome guess)."""
    from workbench.app.push import compute_push_events, load_push_config, skipped_pushes

    cfg = load_push_config(config)
    results = compute_push_events(store, cfg, _ids(runs) or None, force=force)
    skipped = skipped_pushes(results)
    status = skipped_status(skipped, len(results) - len(skipped))
    if json_out:
        # one object per run (a failed run: status "failed" and its reason), as before the skip rule
        typer.echo(json.dumps([{"run_id": r.run_id, "status": r.status, "n_events": r.n_events,
                                "f_max_n": r.f_max_n, "warnings": list(r.warnings),
                                "config_hash": r.config_hash, "reason": r.reason or None} for r in results],
                              indent=2))
        echo_skipped(skipped)
        return status
    import pyarrow as pa

    rows = [{"run_id": r.run_id, "status": r.status, "events": r.n_events, "f_max_n": r.f_max_n,
             "warnings": list(r.warnings)} for r in results]
    typer.echo(format_table(pa.Table.from_pylist(rows), "table") if rows else "no runs in the store")
    echo_skipped(skipped)
    return status


def dataset(
    store: StoreOpt = DEFAULT_STORE,
    config: ConfigOpt = None,
    out: Annotated[Path | None, typer.Option("--out", help="Write the table to this file.")] = None,
    fmt: Annotated[DatasetFormatChoice, typer.Option("--format", help="parquet, csv or json.")]
    = DatasetFormatChoice.parquet,
    json_out: JsonOpt = False,
) -> int:
    """Build the training table: one row per frame with the target obstacle's features and run labels."""
    from workbench.analysis import export_dataset
    from workbench.app.model import load_model_configs, make_dataset, skipped_dataset_runs

    ds = make_dataset(store, load_model_configs(config).dataset)
    skipped = skipped_dataset_runs(ds)
    if out is not None:
        export_dataset(ds.table, fmt.value, out)
    summary = {"n_rows": ds.n_rows, "n_runs": ds.n_runs, "features_hash": ds.features_hash,
               "push_hash": ds.push_hash, "labels_view": ds.labels_view, "out": str(out) if out else None,
               "dropped": {k: list(v) for k, v in ds.dropped.items()}, "skipped": skipped_json(skipped)}
    if json_out:
        typer.echo(json.dumps(summary, indent=2))
        echo_skipped(skipped)
        return skipped_status(skipped)
    per_run = _per_run(ds.table)
    typer.echo(format_table(per_run, "table"))
    typer.echo(f"{ds.n_rows} rows from {ds.n_runs} runs" + (f", written to {out}" if out else ""))
    for reason, ids in ds.dropped.items():
        if ids:
            typer.echo(f"left out ({reason}): {', '.join(ids)}")
    echo_skipped(skipped)
    return skipped_status(skipped)


def _per_run(table: Any) -> Any:
    import duckdb

    con = duckdb.connect(":memory:")
    try:
        con.register("ds", table)
        return con.sql("SELECT run_id, any_value(terrain) AS terrain, any_value(rock) AS rock, "
                       "any_value(outcome) AS outcome, any_value(f_max_n) AS f_max_n, count(*) AS frames "
                       "FROM ds GROUP BY run_id ORDER BY run_id").to_arrow_table()
    finally:
        con.close()


def fit(
    store: StoreOpt = DEFAULT_STORE,
    config: ConfigOpt = None,
    split: Annotated[SplitChoice | None, typer.Option("--split", help="Headline split: run (default) or "
                                                                     "random.")] = None,
    test_size: Annotated[float | None, typer.Option("--test-size", help="Test share (default 0.3).")] = None,
    seed: Annotated[int | None, typer.Option("--seed", help="Split and estimator seed.")] = None,
    estimator: Annotated[str | None, typer.Option("--estimator", help="bayesian_ridge or gaussian_process.")]
    = None,
    out: Annotated[Path, typer.Option("--out", help="Model file to write.")] = DEFAULT_MODEL,
    json_out: JsonOpt = False,
) -> int:
    """Fit the pushability model (StandardScaler + BayesianRidge) and evaluate it on both splits."""
    from workbench.app.model import fit_model, load_model_configs

    overrides = {"split": split.value if split else None, "test_size": test_size, "seed": seed,
                 "estimator": estimator}
    res = fit_model(store, load_model_configs(config, overrides), out)
    if json_out:
        typer.echo(json.dumps({**res.evaluation.as_dict(), "model": str(res.path),
                               "model_id": res.model.model_id, "skipped": skipped_json(res.skipped)},
                              indent=2))
    else:
        typer.echo(_fit_text(res))
    echo_skipped(res.skipped)
    return skipped_status(res.skipped)


def collinearity_note(coefs: Mapping[str, Any]) -> str:
    """A warning line naming the features whose VIF exceeds the collinearity threshold ('' if none).

    ``coefs`` maps feature names to :class:`~workbench.analysis.Coefficient` objects or to their
    ``as_dict()`` form."""
    from workbench.analysis import VIF_COLLINEAR

    vifs = {name: (c.get("vif") if isinstance(c, Mapping) else getattr(c, "vif", None))
            for name, c in coefs.items()}
    high = [(n, float(v)) for n, v in vifs.items() if isinstance(v, float) and v > VIF_COLLINEAR]
    if not high:
        return ""
    listed = ", ".join(f"{n} {v:.0f}" if v < 1e12 else f"{n} inf" for n, v in high)  # 1e15 stands for inf
    return (f"  note: collinear features (VIF > {VIF_COLLINEAR:.0f}): {listed}; the fit and its predictions "
            "stand, but how the effect is shared among them (each one's sign) is not determined")


def _fit_text(res: FitResult) -> str:
    ev = res.evaluation
    lines = [f"{ev.estimator} on {ev.n_rows} frames of {ev.n_runs} runs ({ev.n_dropped_rows} rows with NaN "
             "features left out)"]
    for kind, s in ev.splits.items():
        m = s.metrics
        lines.append(f"  {kind:6} split: train {s.n_train} / test {s.n_test} rows, shared runs "
                     f"{s.shared_runs}; R2 {m['r2']:.3f}  MAE {m['mae']:.2f} N  RMSE {m['rmse']:.2f} N  "
                     f"coverage 68/95 {m['coverage_68']:.2f}/{m['coverage_95']:.2f}  "
                     f"accuracy {m['accuracy']:.2f}  F1 {m['f1']:.2f}")
    if ev.cv is not None:
        cv = ev.cv
        lines.append(f"  grouped {len(cv.folds)}-fold CV: R2 {cv.mean['r2']:.3f} +- {cv.std['r2']:.3f}, "
                     f"MAE {cv.mean['mae']:.2f} N")
    for name, c in ev.coefficients.items():
        lines.append(f"  {name:12} {c.coef:+9.3f} +- {c.std:.3f} N/sd   ({c.coef_original:+.4g} +- "
                     f"{c.std_original:.3g} N per unit)   VIF {c.vif:.3g}")
    note = collinearity_note(ev.coefficients)
    if note:
        lines.append(note)
    lines.append(f"model {res.model.model_id} written to {res.path}")
    return "\n".join(lines)


def predict(
    paths: Annotated[list[Path] | None, typer.Argument(help="Bags to score (ingested first if needed).")]
    = None,
    runs: RunsOpt = None,
    store: StoreOpt = DEFAULT_STORE,
    model: Annotated[Path, typer.Option("--model", help="Model file from 'workbench fit'.")] = DEFAULT_MODEL,
    config: Annotated[Path | None, typer.Option("--config", help="TOML config ([ingest] section).")] = None,
    json_out: JsonOpt = False,
) -> int:
    """Predict f_max, its std, P(pushable) and the decision for every frame's target obstacle."""
    from workbench.app.config import load_ingest_config
    from workbench.app.model import predict as run_predict

    res = run_predict(store, model, paths=list(paths or []), run_ids=_ids(runs),
                      ingest_config=load_ingest_config(config))
    for note in res.notes:
        echo_err(f"note: {note}")
    status = skipped_status(res.skipped, len(res.run_ids))
    if json_out:
        rows = [{k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()}
                for row in res.table.to_pylist()]
        typer.echo(json.dumps({"model_id": res.model.model_id, "run_ids": list(res.run_ids),
                               "notes": list(res.notes), "predictions": rows,
                               "skipped": skipped_json(res.skipped)}, indent=2))
        echo_skipped(res.skipped)
        return status
    cols = ["run_id", "frame_index", "stamp_ns", "obstacle", "f_pred_n", "f_std_n", "p_pushable", "decision",
            "vpp_class"]
    typer.echo(format_table(res.table.select(cols), "table"))
    echo_skipped(res.skipped)
    return status


def register(app: typer.Typer) -> None:
    """Add ``push-events``, ``dataset``, ``fit`` and ``predict`` to ``app``."""
    app.command("push-events")(push_events)
    app.command("dataset")(dataset)
    app.command("fit")(fit)
    app.command("predict")(predict)
