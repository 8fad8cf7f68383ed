"""Commands of the learning stage: ``push-events``, ``dataset``, ``fit``, ``predict``.

Each is parameters -> config -> an ``app`` use case -> printed result and exit status; the use
cases (and with them scikit-learn and the analysis layer) are imported inside the commands. A run
the stage failed on is a ``SKIPPED <run> <reason>`` line on standard error (and in ``--json``'s
``skipped`` list), and the command exits 3. What a fit's numbers cannot carry (too few runs for the
features, metrics not available) is a ``warning: ...`` line each on standard error (and ``--json``'s
``warnings``); the fit still succeeds.
"""

from __future__ import annotations

import enum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from workbench.app.config import DEFAULT_MODEL
from workbench.cli.common import DEFAULT_STORE, StoreOpt, echo_err, format_table, split_list
from workbench.cli.skipped import echo_skipped, skipped_status

if TYPE_CHECKING:
    from workbench.app.push import PushRunResult

__all__ = ["register"]

ConfigOpt = Annotated[Path | None, typer.Option("--config", help="TOML config ([push], [dataset], [model]).")]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")]
RunsOpt = Annotated[list[str] | None, typer.Option("--runs", help="Run ids (repeatable or comma-separated).")]

_PREDICT_COLUMNS = ["run_id", "frame_index", "stamp_ns", "obstacle", "f_pred_n", "f_std_n", "p_pushable",
                    "decision", "vpp_class"]


class SplitChoice(enum.StrEnum):
    """Evaluation splits of ``workbench fit``."""

    run = "run"
    random = "random"


class DatasetFormatChoice(enum.StrEnum):
    """File formats of ``workbench dataset --out``."""

    parquet = "parquet"
    csv = "csv"
    json = "json"


def _push_record(r: PushRunResult) -> dict[str, object]:
    # one object per run (a failed run: status "failed" and its reason), as before the skip rule
    return {"run_id": r.run_id, "status": r.status, "n_events": r.n_events, "f_max_n": r.f_max_n,
            "warnings": list(r.warnings), "config_hash": r.config_hash, "reason": r.reason or None}


def _push_row(r: PushRunResult) -> dict[str, object]:
    return {"run_id": r.run_id, "status": r.status, "events": r.n_events, "f_max_n": r.f_max_n,
            "warnings": list(r.warnings)}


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
    from workbench.cli.output import echo_json, format_rows

    results = compute_push_events(store, load_push_config(config), split_list(runs) or None, force=force)
    skipped = skipped_pushes(results)
    if json_out:
        echo_json([_push_record(r) for r in results])
    else:
        typer.echo(format_rows([_push_row(r) for r in results]) if results else "no runs in the store")
    echo_skipped(skipped)
    return skipped_status(skipped, len(results) - len(skipped))


def dataset(
    store: StoreOpt = DEFAULT_STORE,
    config: ConfigOpt = None,
    out: Annotated[Path | None, typer.Option("--out", help="Write the table to this file.")] = None,
    fmt: Annotated[DatasetFormatChoice, typer.Option("--format", help="parquet, csv or json.")]
    = DatasetFormatChoice.parquet,
    json_out: JsonOpt = False,
) -> int:
    """Build the training table: one row per frame with the target obstacle's features and run labels."""
    from workbench.app.model import load_model_configs, prepare_dataset
    from workbench.cli.output import echo_json

    res = prepare_dataset(store, load_model_configs(config).dataset, out=out, fmt=fmt.value)
    if json_out:
        echo_json(res.as_dict())
    else:
        ds = res.dataset
        typer.echo(format_table(res.per_run(), "table"))
        typer.echo(f"{ds.n_rows} rows from {ds.n_runs} runs" + (f", written to {out}" if out else ""))
        for reason, ids in ds.dropped.items():
            if ids:
                typer.echo(f"left out ({reason}): {', '.join(ids)}")
    echo_skipped(res.skipped)
    return skipped_status(res.skipped)


def fit(
    store: StoreOpt = DEFAULT_STORE,
    config: ConfigOpt = None,
    split: Annotated[SplitChoice | None, typer.Option("--split", help="Headline split: run (default) or "
                                                                     "random.")] = None,
    test_size: Annotated[float | None, typer.Option("--test-size", help="Test share (default 0.3).")] = None,
    seed: Annotated[int | None, typer.Option("--seed", help="Split and estimator seed.")] = None,
    estimator: Annotated[str | None, typer.Option(
        "--estimator", help="censored_bayes (default), bayesian_ridge or gaussian_process.")] = None,
    out: Annotated[Path, typer.Option("--out", help="Model file to write.")] = DEFAULT_MODEL,
    json_out: JsonOpt = False,
) -> int:
    """Fit the pushability model with --estimator, evaluate it on both splits and by grouped CV, save it."""
    from workbench.app.model import fit_model, load_model_configs
    from workbench.cli.output import echo_json, fit_text

    overrides = {"split": split.value if split else None, "test_size": test_size, "seed": seed,
                 "estimator": estimator}
    res = fit_model(store, load_model_configs(config, overrides), out)
    if json_out:
        echo_json(res.as_dict())
    else:
        typer.echo(fit_text(res))
    for line in res.warnings:
        echo_err(f"warning: {line}")
    echo_skipped(res.skipped)
    return skipped_status(res.skipped)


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
    from workbench.cli.output import echo_json

    res = run_predict(store, model, paths=list(paths or []), run_ids=split_list(runs),
                      ingest_config=load_ingest_config(config))
    for note in res.notes:
        echo_err(f"note: {note}")
    if json_out:
        echo_json(res.as_dict())
    else:
        typer.echo(format_table(res.table.select(_PREDICT_COLUMNS), "table"))
    echo_skipped(res.skipped)
    return skipped_status(res.skipped, len(res.run_ids))


def register(app: typer.Typer) -> None:
    """Add ``push-events``, ``dataset``, ``fit`` and ``predict`` to ``app``."""
    app.command("push-events")(push_events)
    app.command("dataset")(dataset)
    app.command("fit")(fit)
    app.command("predict")(predict)
