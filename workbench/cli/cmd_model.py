"""Commands of the learning stage: ``push-events``, ``dataset``, ``fit``, ``predict``, ``evaluate``,
``models``.

Each is parameters -> config -> an ``app`` use case -> printed result and exit status; the use
cases (and with them scikit-learn and the analysis layer) are imported inside the commands. A run
the stage failed on is a ``SKIPPED <run> <reason>`` line on standard error (and in ``--json``'s
``skipped`` list), and the command exits 3. What a fit's numbers cannot carry (too few runs for the
features, metrics not available) is a ``warning: ...`` line each on standard error (and ``--json``'s
``warnings``); the fit still succeeds.

``fit`` registers the model in the store (``models/``, the ``models`` table; ``--out`` writes a copy
too); ``predict`` and ``report`` use the store's latest model unless ``--model`` names a file or a
registered id (prefix); ``models`` lists the registry. ``evaluate`` scores a model (by default the
latest of ``--model-store``, the evaluated store unless given) on another store's labelled runs and
records it in that store's ``evaluations`` table.
"""

from __future__ import annotations

import enum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

from workbench.cli.cmdline import Argument, Group, Option, echo
from workbench.cli.common import DEFAULT_STORE, ClusterOpt, StoreOpt, echo_err, format_table, split_list
from workbench.cli.skipped import echo_skipped, skipped_status
from workbench.core import suffix_help

if TYPE_CHECKING:
    from workbench.app.model import FitResult
    from workbench.app.push import PushRunResult

__all__ = ["register"]

ConfigOpt = Annotated[Path | None, Option("--config", help="TOML config ([push], [dataset], [model]).")]
JsonOpt = Annotated[bool, Option("--json", help="Print JSON instead of a table.")]
RunsOpt = Annotated[list[str] | None, Option(
    "--runs", help="Runs: ids, id prefixes, bag names or paths (repeatable or comma-separated).")]

ModelOpt = Annotated[str | None, Option(
    "--model", metavar="<model>", help="A model file, or the id (or a unique id prefix) of one of the "
    "store's models, see 'workbench models' (default: the store's latest model).")]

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
    force: Annotated[bool, Option("--force", help="Recompute runs already done with this config.")]
    = False,
    json_out: JsonOpt = False,
    cluster: ClusterOpt = None,
) -> int:
    """Detect the pushes in stored runs' force streams (tare, onset, f_max, plateau, outcome guess)."""
    from workbench.app.cluster import cluster_address
    from workbench.app.push import compute_push_events, load_push_config, skipped_pushes
    from workbench.cli.output import echo_json, format_rows
    from workbench.cli.progress import feedback

    with feedback(item_lines=True, err=json_out):
        results = compute_push_events(store, load_push_config(config), split_list(runs) or None, force=force,
                                      cluster=cluster_address(cluster, config))
    skipped = skipped_pushes(results)
    if json_out:
        echo_json([_push_record(r) for r in results])
    else:
        echo(format_rows([_push_row(r) for r in results]) if results else "no runs in the store")
    echo_skipped(skipped)
    return skipped_status(skipped, len(results) - len(skipped))


def dataset(
    store: StoreOpt = DEFAULT_STORE,
    config: ConfigOpt = None,
    out: Annotated[Path | None, Option(
        "--out", help=f"Write the table to this file, in the format its suffix names ({suffix_help()}).")]
    = None,
    fmt: Annotated[DatasetFormatChoice | None, Option(
        "--format", help="parquet, csv or json, whatever the suffix of --out (default: from the suffix).")]
    = None,
    json_out: JsonOpt = False,
) -> int:
    """Build the training table: one row per frame with the target obstacle's features and run labels."""
    from workbench.app.model import load_model_configs, prepare_dataset
    from workbench.cli.output import echo_json

    res = prepare_dataset(store, load_model_configs(config).dataset, out=out, fmt=fmt.value if fmt else None)
    if json_out:
        echo_json(res.as_dict())
    else:
        ds = res.dataset
        echo(format_table(res.per_run(), "table"))
        echo(f"{ds.n_rows} rows from {ds.n_runs} runs"
             + (f", written to {out} ({res.fmt})" if out else ""))
        for reason, ids in ds.dropped.items():
            if ids:
                echo(f"left out ({reason}): {', '.join(ids)}")
    echo_skipped(res.skipped)
    return skipped_status(res.skipped)


def fit(
    store: StoreOpt = DEFAULT_STORE,
    config: ConfigOpt = None,
    split: Annotated[SplitChoice | None, Option("--split", help="Headline split: run (default) or "
                                                               "random.")] = None,
    test_size: Annotated[float | None, Option("--test-size", help="Test share (default 0.3).")] = None,
    seed: Annotated[int | None, Option("--seed", help="Split and estimator seed.")] = None,
    estimator: Annotated[str | None, Option(
        "--estimator", help="censored_bayes (default), bayesian_ridge or gaussian_process.")] = None,
    out: Annotated[Path | None, Option(
        "--out", help="Also write the model to this file (it is always registered in the store).")] = None,
    json_out: JsonOpt = False,
) -> int:
    """Fit the pushability model with --estimator, evaluate it on both splits and by grouped CV, and
    register it in the store (the latest model, which predict and report use by default).

    The model id is a hash of the training data, the configs and the estimator: fitting the same
    data and configs again gives the same id (one registry row; its fit time is updated)."""
    from workbench.app.model import fit_model, load_model_configs
    from workbench.cli.output import echo_json, fit_text

    overrides = {"split": split.value if split else None, "test_size": test_size, "seed": seed,
                 "estimator": estimator}
    res = fit_model(store, load_model_configs(config, overrides), out)
    if json_out:
        echo_json(res.as_dict())
    else:
        echo(fit_text(res))
        if res.registered is not None:
            echo(_registered_text(res, store))
    for line in res.warnings:
        echo_err(f"warning: {line}")
    echo_skipped(res.skipped)
    return skipped_status(res.skipped)


def predict(
    paths: Annotated[list[Path] | None, Argument(help="Bags to score (ingested first if needed).")]
    = None,
    runs: RunsOpt = None,
    store: StoreOpt = DEFAULT_STORE,
    model: ModelOpt = None,
    config: Annotated[Path | None, Option(
        "--config", help="TOML config: [ingest]; [features], [frames] and [push] for new bags when the model "
        "does not record its own.")] = None,
    json_out: JsonOpt = False,
) -> int:
    """Predict f_max, its std, P(pushable) and the decision for every frame's target obstacle.

    Bags not in the store are ingested first, with the features (the model's feature config) and
    push events, as 'workbench ingest' does; runs without those features get them computed."""
    from workbench.app.config import load_ingest_config
    from workbench.app.model import predict as run_predict
    from workbench.cli.output import echo_json

    res = run_predict(store, model, paths=list(paths or []), run_ids=split_list(runs),
                      ingest_config=load_ingest_config(config), config=config)
    for note in res.notes:
        echo_err(f"note: {note}")
    if json_out:
        echo_json(res.as_dict())
    else:
        echo(format_table(res.table.select(_PREDICT_COLUMNS), "table"))
    echo_skipped(res.skipped)
    return skipped_status(res.skipped, len(res.run_ids))


def evaluate(
    store: StoreOpt = DEFAULT_STORE,
    model: Annotated[str | None, Option(
        "--model", metavar="<model>", help="A model file, or the id (or a unique id prefix) of a model of "
        "--model-store (default: its latest model).")] = None,
    model_store: Annotated[Path | None, Option(
        "--model-store", metavar="<path>", help="The store the model was fitted on, where --model ids are "
        "looked up (default: --store).")] = None,
    config: Annotated[Path | None, Option(
        "--config", help="TOML config: [features] and [frames] when neither the model nor its store records "
        "its feature config.")] = None,
    json_out: JsonOpt = False,
) -> int:
    """Score a model on the labelled runs of --store (a campaign it was not fitted on): every frame
    predicted with the model's feature and push configs, the metrics of 'workbench fit' under their
    own names, per run too; recorded in the store's evaluations table for the report.

    Runs without features under the model's feature config get them computed from their bags."""
    from workbench.app.model import evaluate as run_evaluate
    from workbench.cli.output import echo_json, evaluate_text

    res = run_evaluate(store, model, model_store=model_store, config=config)
    for note in res.notes:
        echo_err(f"note: {note}")
    if json_out:
        echo_json(res.as_dict())
    else:
        echo(evaluate_text(res))
    echo_skipped(res.skipped)
    return skipped_status(res.skipped)


def _registered_text(res: FitResult, store: Path) -> str:
    import time

    entry = res.registered
    assert entry is not None
    text = f"registered in {store} as its latest model"
    if entry.refitted:
        first = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(entry.created_ns / 1e9))
        text = f"same data and configs as the fit of {first}, so the same id: {text} again"
    where = f" (file {entry.path})" if res.path != entry.path else ""
    return f"{text}{where}; predict and report use it by default, 'workbench models' lists them"


def models(
    store: StoreOpt = DEFAULT_STORE,
    json_out: JsonOpt = False,
) -> int:
    """List the models fitted on the store, the latest first: id, when fitted, estimator, runs and
    frames, headline metrics (query the models table for configs and every metric)."""
    from workbench.app.catalog import list_models

    table = list_models(store, full=json_out)
    if json_out:
        echo(format_table(table, "json"))
    elif table.num_rows:
        echo(format_table(table, "table"))
    else:
        echo(f"no models in {store}; fit one with 'workbench fit'")
    return 0


def register(app: Group) -> None:
    """Add ``push-events``, ``dataset``, ``fit``, ``predict``, ``evaluate`` and ``models`` to ``app``."""
    app.command("push-events")(push_events)
    app.command("dataset")(dataset)
    app.command("fit")(fit)
    app.command("predict")(predict)
    app.command("evaluate")(evaluate)
    app.command("models")(models)
