"""The dataset, fit and predict use cases.

* :func:`make_dataset`: compute the push events the dataset needs (runs not done yet with its push
  config), then build the training table from the store; :func:`prepare_dataset` also writes it to
  a file and summarises it per run.
* :func:`fit_model`: build the dataset, fit and evaluate (both splits, grouped CV), register the
  model in the store (``models/<id>.pkl`` and its row of the ``models`` table) with its provenance
  (configs, data hash, feature config, store snapshot, package versions, metrics, runs left out),
  and write it to a file too when asked. The id is a hash of the training table, the configs and
  the estimator: fitting the same data and configs again gives the same id and keeps one registry
  row (its ``created_ns`` stays, ``fitted_ns`` becomes the new fit's, so it is the latest again).
* :func:`resolve_model`: the model a command means: a file, a registered id or id prefix, or (none
  named) the store's latest model.
* :func:`predict`: ingest new bags if given, with the features and push events the model needs (its
  feature config), compute the features of named runs that lack them, then score every frame's
  target obstacle of the runs and store the predictions under the model's id.
* :func:`evaluate`: score a model (often fitted on another store) on the labelled runs of a store,
  with the model's feature and push configs (features computed where the store lacks them), under
  the metric names of ``fit`` over every frame and per run, and record it in that store's
  ``evaluations`` table (one row per model, the latest evaluation wins).

One run's failure costs that run only: a run whose push detection or scoring raises is left out,
named with the reason in the result's ``skipped`` (and in the model file's ``skipped_runs``).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Final, cast

import pyarrow as pa
import pyarrow.compute as pc

from workbench.analysis import (
    VIF_COLLINEAR,
    Dataset,
    DatasetConfig,
    DatasetFormat,
    Evaluation,
    FitConfig,
    PushabilityModel,
    build_dataset,
    check_features,
    collinearity_warning,
    export_dataset,
    fit_and_evaluate,
    frames_for_prediction,
    load_model,
    matrices,
    model_id_for,
    predict_frames,
    save_model,
    table_hash,
)
from workbench.app.config import IngestConfig
from workbench.app.faults import RUN_FAULTS, SkippedRun, fault_reason, skipped_from
from workbench.app.ingest import IngestResult, ingest
from workbench.app.perception import PerceptionConfig, compute_features, load_perception_config
from workbench.app.provenance import package_versions
from workbench.app.push import compute_push_events, load_push_config, skipped_pushes
from workbench.core import (
    AnalysisError,
    ConfigError,
    StoreError,
    UsageError,
    config_from_mapping,
    config_hash,
    config_to_dict,
    format_for,
    load_config,
)
from workbench.features import PushConfig
from workbench.store import STORE_FILE, TABLES, ModelEntry, Store, sql_list

__all__ = ["DatasetResult", "EvaluateResult", "FitResult", "ModelSetup", "PredictResult", "collinearity_note",
           "evaluate", "fit_model", "load_model_configs", "make_dataset", "predict", "prepare_dataset",
           "resolve_model", "skipped_dataset_runs"]


@dataclass(frozen=True)
class ModelSetup:
    """The dataset and fit configs of one model (hashed together into the model's config hash)."""

    dataset: DatasetConfig = field(default_factory=DatasetConfig)
    model: FitConfig = field(default_factory=FitConfig)


def load_model_configs(path: Path | None, overrides: dict[str, Any] | None = None) -> ModelSetup:
    """``[dataset]``, ``[push]`` and ``[model]`` of a TOML file (defaults when ``path`` is None);
    ``overrides`` apply to ``[model]`` (e.g. ``{"split": "random"}``)."""
    dataset = load_config(DatasetConfig, path, section="dataset")
    dataset = replace(dataset, push=load_push_config(path))
    model = load_config(FitConfig, path, overrides, section="model")
    return ModelSetup(dataset, model)


def make_dataset(store_root: Path, config: DatasetConfig | None = None, *, compute_push: bool = True
                 ) -> Dataset:
    """The training table of the store at ``store_root``.

    With ``compute_push`` the push events of runs not yet processed with ``config.push`` are
    computed and stored first (so the table's f_max is always the stored one); a run whose detection
    fails is left out, its reason in :attr:`~workbench.analysis.Dataset.skipped`.
    """
    cfg = config or DatasetConfig()
    failed: dict[str, str] = {}
    if compute_push:
        failed = {s.run_id: f"push detection failed: {s.reason}"
                  for s in skipped_pushes(compute_push_events(store_root, cfg.push))}
    return build_dataset(Store.open(store_root, readonly=True), cfg, failed=failed)


def skipped_dataset_runs(dataset: Dataset, stage: str = "dataset") -> tuple[SkippedRun, ...]:
    """The runs ``dataset`` left out because a stage failed on them, as ``stage``'s skipped runs."""
    return skipped_from(stage, dataset.skipped)


@dataclass(frozen=True)
class DatasetResult:
    """What ``workbench dataset`` made: the training table and the file it was written to (if any),
    in which format."""

    dataset: Dataset
    out: Path | None = None
    fmt: DatasetFormat | None = None

    @property
    def skipped(self) -> tuple[SkippedRun, ...]:
        """Runs left out because a stage failed on them, with the reason."""
        return skipped_dataset_runs(self.dataset)

    def as_dict(self) -> dict[str, Any]:
        """The summary as plain data: counts, config hashes, the labels view, the file, runs left out."""
        ds = self.dataset
        return {"n_rows": ds.n_rows, "n_runs": ds.n_runs, "features_hash": ds.features_hash,
                "push_hash": ds.push_hash, "labels_view": ds.labels_view,
                "out": str(self.out) if self.out else None, "format": self.fmt,
                "dropped": {k: list(v) for k, v in ds.dropped.items()},
                "skipped": [s.as_dict() for s in self.skipped]}

    def per_run(self) -> pa.Table:
        """One row per run: run_id, terrain, rock, outcome, f_max_n and the number of frames."""
        import duckdb

        con = duckdb.connect(":memory:")
        try:
            con.register("ds", self.dataset.table)
            return con.sql("SELECT run_id, any_value(terrain) AS terrain, any_value(rock) AS rock, "
                           "any_value(outcome) AS outcome, any_value(f_max_n) AS f_max_n, count(*) AS frames "
                           "FROM ds GROUP BY run_id ORDER BY run_id").to_arrow_table()
        finally:
            con.close()


def prepare_dataset(store_root: Path, config: DatasetConfig | None = None, *, out: Path | None = None,
                    fmt: DatasetFormat | None = None) -> DatasetResult:
    """Build the training table (:func:`make_dataset`) and, when ``out`` is given, write it there as
    ``fmt`` (parquet, csv or json; None: the format ``out``'s suffix names, see
    :func:`~workbench.core.format_for`, checked before the table is built)."""
    kind = cast("DatasetFormat", format_for(out, fmt)) if out is not None else None
    dataset = make_dataset(store_root, config)
    if out is not None and kind is not None:
        export_dataset(dataset.table, kind, out)
    return DatasetResult(dataset, out, kind)


@dataclass(frozen=True)
class FitResult:
    """What ``workbench fit`` made: the evaluation, the saved model (with its id), the model file
    (``--out`` when given, else the store's), the dataset and the model's registry entry."""

    evaluation: Evaluation
    model: PushabilityModel
    path: Path
    dataset: Dataset
    registered: ModelEntry | None = None

    @property
    def skipped(self) -> tuple[SkippedRun, ...]:
        """Runs left out because a stage failed on them, with the reason."""
        return skipped_dataset_runs(self.dataset, "fit")

    @property
    def warnings(self) -> tuple[str, ...]:
        """Why the fit's numbers may mean little, one line each (the evaluation's ``warnings``)."""
        return self.evaluation.warnings

    def as_dict(self) -> dict[str, Any]:
        """The evaluation as plain data, with the model file, the model's id, its registry entry (the
        store's file, when first and last fitted, whether it was a refit) and the runs left out."""
        entry = self.registered
        registry = None if entry is None else {
            "file": str(entry.path), "created_ns": entry.created_ns, "fitted_ns": entry.fitted_ns,
            "refitted": entry.refitted}
        return {**self.evaluation.as_dict(), "model": str(self.path), "model_id": self.model.model_id,
                "registered": registry, "skipped": [s.as_dict() for s in self.skipped]}


def collinearity_note(coefs: Mapping[str, Any]) -> str:
    """A warning line naming the features whose VIF exceeds the collinearity threshold ('' if none).

    ``coefs`` maps feature names to :class:`~workbench.analysis.Coefficient` objects or to their
    ``as_dict()`` form."""
    vifs = {name: (c.get("vif") if isinstance(c, Mapping) else getattr(c, "vif", None))
            for name, c in coefs.items()}
    text = collinearity_warning(vifs, VIF_COLLINEAR)
    return f"  note: {text}" if text else ""


def fit_model(store_root: Path, setup: ModelSetup | None = None, out: Path | None = None) -> FitResult:
    """Build the dataset, fit and evaluate the model, register it in the store (the latest model) and,
    when ``out`` is given, write it there too.

    The model's id is :func:`~workbench.analysis.model_id_for` of the training table, the configs
    and the estimator, so a refit of the same data and configs has the same id and replaces the
    registry's file and row (keeping the row's ``created_ns``)."""
    cfg = setup or ModelSetup()
    fit_cfg = cfg.model
    if out is not None and not Path(out).parent.is_dir():
        raise AnalysisError(f"cannot save the model to {out}: directory {Path(out).parent} does not exist")
    dataset = make_dataset(store_root, cfg.dataset)
    data = matrices(dataset.table, fit_cfg.features, fit_cfg.target)
    if data.x.shape[0] < 2:
        raise AnalysisError(f"the dataset has {data.x.shape[0]} usable row(s) (rows with NaN features are "
                            "left out); ingest more runs")
    pipeline, evaluation = fit_and_evaluate(data, fit_cfg)
    store = Store.open(store_root)
    data_hash = table_hash(dataset.table)
    setup_hash = config_hash(cfg)
    model = PushabilityModel(
        pipeline=pipeline, estimator=fit_cfg.estimator, features=tuple(fit_cfg.features),
        target=fit_cfg.target,
        delta_n=fit_cfg.delta_n, p_min=fit_cfg.p_min, features_hash=dataset.features_hash,
        push_hash=dataset.push_hash, config=config_to_dict(cfg), config_hash=setup_hash,
        run_ids=dataset.run_ids, versions=package_versions(),
        metrics={**evaluation.as_dict(), "dropped_runs": {k: list(v) for k, v in dataset.dropped.items()}},
        skipped_runs=dict(dataset.skipped), data_hash=data_hash,
        feature_config=_recorded_feature_config(store, dataset.features_hash, dataset.run_ids),
        model_id=model_id_for(data_hash, setup_hash, fit_cfg.estimator),
    )
    entry = store.models.register(_registry_row(model, dataset, evaluation),
                                  lambda path: save_model(model, path))
    if out is not None:
        save_model(model, Path(out))
    return FitResult(evaluation, model, Path(out) if out is not None else entry.path, dataset, entry)


def _registry_row(model: PushabilityModel, dataset: Dataset, evaluation: Evaluation) -> dict[str, Any]:
    """The model's row of the ``models`` table (the registry fills in the times and the file)."""
    head = evaluation.headline.metrics
    return {
        "model_id": model.model_id, "estimator": model.estimator, "target": model.target,
        "features": list(model.features), "n_runs": dataset.n_runs, "n_rows": dataset.n_rows,
        "data_hash": model.data_hash, "config_hash": model.config_hash, "features_hash": model.features_hash,
        "push_hash": model.push_hash, "split": evaluation.split,
        "r2": float(head["r2"]), "mae_n": float(head["mae"]), "rmse_n": float(head["rmse"]),
        "config_json": _json_text(model.config), "metrics_json": _json_text(model.metrics),
        "workbench_version": str(model.versions.get("workbench", "")),
    }


def _json_text(value: Any) -> str:
    """``value`` as JSON text with sorted keys, NaN and infinities as null."""
    def plain(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, Mapping):
            return {str(k): plain(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [plain(x) for x in v]
        return v

    return json.dumps(plain(value), sort_keys=True, allow_nan=False, default=str)


def _perception_from(doc: object, features_hash: str) -> PerceptionConfig | None:
    """The feature config of plain data ``doc`` when it is one and hashes to ``features_hash``."""
    if not isinstance(doc, Mapping):
        return None
    try:
        cfg = config_from_mapping(PerceptionConfig, doc, where="the recorded feature config")
    except (ConfigError, TypeError, ValueError):
        return None
    return cfg if cfg.key == features_hash else None


def _recorded_feature_config(store: Store, features_hash: str, run_ids: Sequence[str]
                             ) -> dict[str, Any] | None:
    """The feature config the store recorded for ``features_hash`` (in the manifest of a run's
    features), as plain data; None when no run of ``run_ids`` recorded one that hashes to it."""
    for run_id in run_ids[:5]:
        try:
            prov = store.manifest(run_id, features_hash).get("provenance")
        except StoreError:
            continue
        doc = prov.get("feature_config") if isinstance(prov, dict) else None
        cfg = _perception_from(doc, features_hash)
        if cfg is not None:
            return config_to_dict(cfg)
    return None


def _is_model_path(text: str) -> bool:
    """Whether a ``--model`` value is meant as a file (a separator, ``~``, ``.`` or a ``.pkl`` suffix)."""
    seps = {"/", os.sep, *([os.altsep] if os.altsep else [])}
    return (any(s in text for s in seps) or text.startswith(("~", ".")) or text.lower().endswith(".pkl"))


def resolve_model(store_root: Path, model: Path | str | None = None) -> tuple[PushabilityModel, Path]:
    """The model ``model`` names and its file: a model file (a path), else the id or a unique id
    prefix of a model in the store's registry; None: the store's latest model (the one fitted last).

    An :class:`AnalysisError` for a file that is not a model or a store without models; a
    :class:`~workbench.store.ModelNameError` (exit status 2) for an id that names no model or several."""
    text = None if model is None else str(model).strip()
    if text:
        path = Path(text).expanduser()
        if path.is_file() or _is_model_path(text):
            return load_model(path), path
    root = Path(store_root)
    if not (root / STORE_FILE).is_file():
        what = f"model {text!r}" if text else "the latest model"
        raise AnalysisError(f"cannot find {what}: there is no store at {root}; pass --model FILE or --store")
    store = Store.open(root, readonly=True)
    entry = store.models.resolve(text) if text else store.models.latest()
    if entry is None:
        raise AnalysisError(f"no model in the store at {store.root}; fit one with 'workbench fit' or pass "
                            "--model FILE")
    return load_model(entry.path), entry.path


@dataclass(frozen=True)
class PredictResult:
    """Predictions (the ``predictions`` table's columns), the model, the runs scored, the ingest
    results of the bags given, notes (runs without a target obstacle) and the runs (or bags that
    could not be ingested, by path) skipped with the reason."""

    table: pa.Table
    model: PushabilityModel
    run_ids: tuple[str, ...]
    ingest_results: tuple[IngestResult, ...] = ()
    notes: tuple[str, ...] = ()
    skipped: tuple[SkippedRun, ...] = ()

    def as_dict(self) -> dict[str, Any]:
        """Plain data (JSON): the model's id, the runs, the notes, one object per prediction (non-finite
        numbers as None) and the runs skipped."""
        rows = [{k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()}
                for row in self.table.to_pylist()]
        return {"model_id": self.model.model_id, "run_ids": list(self.run_ids), "notes": list(self.notes),
                "predictions": rows, "skipped": [s.as_dict() for s in self.skipped]}


def predict(store_root: Path, model_path: Path | str | None = None, *, paths: Sequence[Path] = (),
            run_ids: Sequence[str] = (), ingest_config: IngestConfig | None = None,
            config: Path | None = None, jobs: int = 1, store_predictions: bool = True) -> PredictResult:
    """Score the target obstacle of every frame of the runs (``run_ids`` plus the bags ``paths``).

    ``model_path`` names the model (:func:`resolve_model`: a file, a registered id or id prefix;
    None: the store's latest). Bags not in the store yet are ingested, with the features and push
    events computed as ``workbench ingest`` does, under the model's feature config (the one the
    model, or else the store, recorded for its ``features_hash``; else ``[features]``/``[frames]`` of
    ``config``, the default profile without one); stored bags and named runs without features under
    the model's config get them computed when that config is known. Predictions are stored as each
    run's ``predictions`` under the model's id (replacing earlier ones of the same model) unless
    ``store_predictions`` is False. A bag that cannot be ingested, or a run whose features, scoring
    or storing fails, is skipped (``skipped`` says why) and the others go on; an
    :class:`AnalysisError` when no bag given could be ingested and no run id was given.
    """
    if not paths and not run_ids:
        raise UsageError("give bags to score or --runs with run ids of the store")
    model, model_path = resolve_model(store_root, model_path)
    perception, push = _model_stages(model, store_root, config)
    results: tuple[IngestResult, ...] = ()
    ids = list(run_ids)
    skipped: dict[str, str] = {}
    if paths:
        results = tuple(ingest(list(paths), store_root, ingest_config or IngestConfig(), jobs=jobs,
                               perception=perception, push=push))
        failed = [r for r in results if r.run_id is None]
        if failed and len(failed) == len(results) and not ids:
            raise AnalysisError(f"cannot score {failed[0].path}: {failed[0].message}")
        skipped.update({str(r.path): f"not ingested: {r.message}" for r in failed})
        ids += [r.run_id for r in results if r.run_id is not None and r.run_id not in ids]
    store = Store.open(store_root, readonly=not store_predictions)
    ids = store.resolve_runs(ids)  # ids, id prefixes, bag names, paths
    if perception.key == model.features_hash:
        skipped.update(_missing_features(store, perception, ids))
        ids = [r for r in ids if r not in skipped]
    frames = frames_for_prediction(store, ids, model.features_hash)
    scored = set(frames.column("run_id").to_pylist()) if frames.num_rows else set()
    notes = _model_notes(model) + _unscored(store, model, [r for r in ids if r not in scored])
    tables: list[pa.Table] = []
    for run_id in ids:
        try:
            rows = _predict_run(store, model, model_path, frames, run_id, store_predictions)
        except RUN_FAULTS as err:
            skipped[run_id] = fault_reason(err)
            continue
        tables.append(rows)
    scored_tables = [t for t in tables if t.num_rows]  # a run with nothing to score has the store's schema
    table = pa.concat_tables(scored_tables) if scored_tables else _empty_predictions()
    return PredictResult(table, model, tuple(r for r in ids if r not in skipped), results, tuple(notes),
                         skipped_from("predict", skipped))


def _model_stages(model: PushabilityModel, store_root: Path, config: Path | None
                  ) -> tuple[PerceptionConfig, PushConfig]:
    """The feature and push configs that new bags are ingested with for ``model``: the feature config
    it records (else the one the store at ``store_root`` recorded for its ``features_hash``, else the
    ``[features]``/``[frames]`` of ``config``) and the push config of its dataset (else ``[push]``)."""
    perception = _perception_from(model.feature_config, model.features_hash)
    if perception is None and (Path(store_root) / STORE_FILE).is_file():
        store = Store.open(store_root, readonly=True)
        recorded = _recorded_feature_config(store, model.features_hash, store.run_ids(model.features_hash))
        perception = _perception_from(recorded, model.features_hash)
    if perception is None:
        perception = load_perception_config(config)
    dataset = model.config.get("dataset")
    push_doc = dataset.get("push") if isinstance(dataset, Mapping) else None
    try:
        push = (config_from_mapping(PushConfig, push_doc, where="the model's push config")
                if isinstance(push_doc, Mapping) else load_push_config(config))
    except (ConfigError, TypeError, ValueError):
        push = load_push_config(config)
    return perception, push


def _missing_features(store: Store, perception: PerceptionConfig, run_ids: Sequence[str]) -> dict[str, str]:
    """Compute the features under ``perception`` of the runs that lack them (re-reading their bags);
    the runs whose features could not be computed, with the reason."""
    missing = [r for r in run_ids if not store.has_run(r, scope_key=perception.key)]
    if not missing:
        return {}
    results = compute_features(store.root, perception, missing)
    return {r.run_id: f"features could not be computed: {r.message}" for r in results if r.status == "failed"}


def _predict_run(store: Store, model: PushabilityModel, model_path: Path, frames: pa.Table, run_id: str,
                 store_predictions: bool) -> pa.Table:
    """Score one run's frames (rows of ``frames``) and store them under the model's id."""
    mine = frames.filter(pc.equal(frames.column("run_id"), run_id)) if frames.num_rows else frames
    rows = predict_frames(model, mine) if mine.num_rows else _empty_predictions()
    if store_predictions:
        with store.begin_run(run_id, scope_key=model.model_id, force=True) as writer:
            if rows.num_rows:
                writer.append("predictions", rows)
            writer.set_provenance(kind="predictions", model_id=model.model_id, model_path=str(model_path),
                                  versions=package_versions())
            writer.commit()
    return rows


def _model_notes(model: PushabilityModel) -> list[str]:
    """A note when the model file says its fit had too few runs for its features."""
    fit = model.metrics.get("adequacy")
    if not isinstance(fit, Mapping) or fit.get("enough", True):
        return []
    return [f"model {model.model_id} was fitted on {fit.get('n_runs')} runs ({fit.get('n_exact_runs')} "
            f"with an exact f_max) for {fit.get('n_features')} feature(s): too few runs for the features, so "
            "its predictions are rough; refit with more runs or fewer features"]


def _unscored(store: Store, model: PushabilityModel, run_ids: Sequence[str]) -> list[str]:
    """Notes for runs without a target obstacle under the model's feature config; an error when
    their features exist under another config only (they would need another model)."""
    if not run_ids:
        return []
    ids = sql_list(run_ids)
    other = store.query(f"SELECT DISTINCT run_id, config_hash FROM obstacles WHERE run_id IN ({ids}) "
                        "ORDER BY run_id, config_hash").to_pylist()
    for row in other:
        check_features(model, str(row["config_hash"]), [str(row["run_id"])])
    return [f"run {r}: no target obstacle in any frame under feature config {model.features_hash}; "
            "nothing to score" for r in run_ids]


def _empty_predictions() -> pa.Table:
    return TABLES["predictions"].empty()


# ---------------------------------------------------------------------------------------- evaluate

_EVAL_METRICS: Final = ("r2", "mae", "rmse", "r2_moved", "mae_moved", "rmse_moved", "n_moved", "r2_all",
                        "r2_censored", "mae_censored", "rmse_censored", "n_censored", "coverage_68",
                        "coverage_95", "accuracy", "f1")
"""The metrics ``workbench evaluate`` reports, under the names ``workbench fit`` gives them."""
_EVAL_COLUMNS: Final = {"mae": "mae_n", "rmse": "rmse_n", "mae_moved": "mae_moved_n",
                        "rmse_moved": "rmse_moved_n", "mae_censored": "mae_censored_n",
                        "rmse_censored": "rmse_censored_n"}
"""Metric name -> its column of the ``evaluations`` table (where the unit is in the column's name)."""


@dataclass(frozen=True)
class EvaluateResult:
    """A model scored on the labelled runs of a store (``workbench evaluate``).

    ``metrics``: every frame of ``dataset`` (the store's runs with a valid label, a target obstacle
    and a push, under the model's feature and push configs) scored as ``fit`` scores a test split
    (:func:`~workbench.analysis.score`), ``unavailable`` saying why any is NaN; ``run_metrics``: the
    same with one row per run (the median prediction of its frames against its f_max), whose rows
    are ``per_run``; ``in_campaign``: the model file's own figures (its splits and pooled CV), to
    compare with; ``model_store``: the store the model was fitted on (None when its file is not in
    a store); ``computed_features``: runs whose features under the model's config were computed
    first; ``notes``: what the numbers mean less for (runs the model was trained on)."""

    model: PushabilityModel
    model_path: Path
    model_store: Path | None
    store: Path
    dataset: Dataset
    metrics: Mapping[str, float]
    unavailable: Mapping[str, str]
    run_metrics: Mapping[str, float]
    run_unavailable: Mapping[str, str]
    per_run: tuple[Mapping[str, Any], ...]
    n_rows: int
    in_campaign: Mapping[str, Mapping[str, Any]]
    n_shared_runs: int
    evaluated_ns: int = 0
    computed_features: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    skipped: tuple[SkippedRun, ...] = ()

    def as_dict(self) -> dict[str, Any]:
        """Plain data (JSON, NaN as None): the model and stores, counts, the metrics at the top level
        (keys of ``fit``), ``runs`` (the per-run metrics), ``per_run`` rows, ``in_campaign``, notes,
        the runs the dataset left out (``dropped``, by reason) and the runs skipped."""
        head = {
            "model_id": self.model.model_id, "model": str(self.model_path),
            "model_store": None if self.model_store is None else str(self.model_store),
            "store": str(self.store), "evaluated_ns": self.evaluated_ns, "estimator": self.model.estimator,
            "features_hash": self.model.features_hash, "push_hash": self.model.push_hash,
            "n_runs": self.dataset.n_runs, "n_rows": self.n_rows, "n_shared_runs": self.n_shared_runs,
            "dropped": {k: list(v) for k, v in self.dataset.dropped.items() if v}}
        return cast("dict[str, Any]", _plain({
            **head, **{k: self.metrics[k] for k in _EVAL_METRICS}, "unavailable": dict(self.unavailable),
            "runs": {k: self.run_metrics[k] for k in _EVAL_METRICS},
            "runs_unavailable": dict(self.run_unavailable), "per_run": [dict(r) for r in self.per_run],
            "in_campaign": {k: dict(v) for k, v in self.in_campaign.items()},
            "computed_features": list(self.computed_features), "notes": list(self.notes),
            "skipped": [s.as_dict() for s in self.skipped]}))


def evaluate(store_root: Path, model: Path | str | None = None, *, model_store: Path | None = None,
             config: Path | None = None) -> EvaluateResult:
    """Score ``model`` on the labelled runs of the store at ``store_root`` and record the result in
    its ``evaluations`` table (replacing an earlier evaluation of the same model).

    ``model``: a model file, or a registered id (prefix) of the store ``model_store`` (default: the
    evaluated store); None: the latest model of ``model_store``. The dataset is built with the
    model's feature config (``features_hash``) and push config; runs without features under that
    config get them computed from their bags when the feature config is known (recorded by the
    model or its store, else ``[features]``/``[frames]`` of ``config``), and an
    :class:`AnalysisError` says what to run when no run has them and they cannot be computed. Every
    frame is predicted and scored as ``fit`` scores a test split; a run the push detector or the
    feature computation fails on is skipped."""
    root = Path(store_root)
    source_root = Path(model_store) if model_store is not None else root
    if model is None and model_store is None and (root / STORE_FILE).is_file() \
            and Store.open(root, readonly=True).models.latest() is None:
        raise AnalysisError(f"no model in the store at {root} to evaluate; name one with --model FILE, or "
                            "--model ID --model-store STORE (the store it was fitted on)")
    fitted, path = resolve_model(source_root, model)
    fitted_on = _model_home(path)
    if not (root / STORE_FILE).is_file():
        raise AnalysisError(f"there is no store at {root} to evaluate {fitted.model_id} on; pass --store")
    perception, push = _model_stages(fitted, fitted_on or source_root, config)
    store = Store.open(root)
    computed, failed = _evaluation_features(store, fitted, perception)
    push_failed = {s.run_id: f"push detection failed: {s.reason}"
                   for s in skipped_pushes(compute_push_events(root, push))}
    dataset = build_dataset(Store.open(root, readonly=True),
                            DatasetConfig(features_hash=fitted.features_hash, push=push),
                            failed={**failed, **push_failed})
    scored = _score_dataset(fitted, dataset)
    shared = sorted(set(dataset.run_ids) & set(fitted.run_ids))
    notes = _model_notes(fitted)
    if shared:
        notes.append(f"{len(shared)} of the {dataset.n_runs} runs scored are runs the model was trained on: "
                     "these figures are in-sample, not a campaign it was not fitted on")
    result = EvaluateResult(fitted, path, fitted_on, store.root, dataset, *scored,
                            in_campaign=_in_campaign(fitted.metrics), n_shared_runs=len(shared),
                            computed_features=computed, notes=tuple(notes),
                            skipped=skipped_dataset_runs(dataset, "evaluate"))
    evaluated = store.evaluations.record(_evaluation_row(result))
    return replace(result, evaluated_ns=evaluated)


def _model_home(path: Path) -> Path | None:
    """The store whose ``models/`` folder holds the model file ``path`` (None when it is not in one)."""
    folder = Path(path).expanduser().resolve().parent
    return folder.parent if folder.name == "models" and (folder.parent / STORE_FILE).is_file() else None


def _evaluation_features(store: Store, model: PushabilityModel, perception: PerceptionConfig
                         ) -> tuple[tuple[str, ...], dict[str, str]]:
    """Compute the features under the model's config of the runs that lack them, when that config is
    known; the runs computed and those that failed (with the reason). An :class:`AnalysisError`
    when no run has them and they cannot be computed here."""
    runs = store.run_ids()
    have = set(store.run_ids(model.features_hash))
    missing = [r for r in runs if r not in have]
    if not missing:
        return (), {}
    if perception.key != model.features_hash:
        if have:
            return (), {}  # the runs with features are scored; dataset.dropped names the others
        present = store.query("SELECT DISTINCT config_hash FROM obstacles ORDER BY 1").column(0).to_pylist()
        raise AnalysisError(
            f"the store at {store.root} has no features under the model's feature config "
            f"{model.features_hash} (it has: {', '.join(map(str, present)) or 'none'}), and neither the "
            "model nor its store records that config, so they cannot be computed here; compute them with "
            f"'workbench features --store {store.root} --config FILE' (the [features] and [frames] the model "
            "was fitted with) or give that FILE to evaluate with --config")
    failed = _missing_features(store, perception, missing)
    return tuple(r for r in missing if r not in failed), failed


def _score_dataset(model: PushabilityModel, dataset: Dataset) -> tuple[
        dict[str, float], dict[str, str], dict[str, float], dict[str, str], tuple[dict[str, Any], ...], int]:
    """Every usable frame of ``dataset`` predicted by ``model`` and scored as ``fit`` scores a test
    split, then one row per run (median prediction); the metrics, their reasons, the run metrics,
    theirs, the per-run rows and the number of frames scored."""
    import numpy as np

    from workbench.analysis import metric_reasons, p_pushable, score

    data = matrices(dataset.table, model.features, model.target)
    if data.x.shape[0] == 0:
        raise AnalysisError(f"no frame of the {dataset.n_runs} run(s) has every feature of the model "
                            f"({', '.join(model.features)}) as a number; nothing to score")
    cfg = FitConfig(delta_n=model.delta_n, p_min=model.p_min)
    held = np.zeros(data.y.size, dtype=bool) if data.censored is None else data.censored
    mean, std = model.predict(data.x)
    metrics = score(data.y, mean, std, cfg, held)
    p = p_pushable(mean, std, model.delta_n)
    table = dataset.table.filter(pa.array(data.kept))
    ids = table.column("run_id").to_pylist()
    rows = []
    for g in np.unique(data.groups):
        mine = data.groups == g
        i = int(np.flatnonzero(mine)[0])
        f_pred = float(np.median(mean[mine]))
        rows.append({"run_id": ids[i], "terrain": table.column("terrain")[i].as_py(),
                     "rock": table.column("rock")[i].as_py(), "outcome": table.column("outcome")[i].as_py(),
                     "held": bool(held[i]), "f_max_n": float(data.y[i]), "f_pred_n": f_pred,
                     "f_std_n": float(np.median(std[mine])), "error_n": float(data.y[i]) - f_pred,
                     "p_pushable": float(np.median(p[mine])), "n_frames": int(mine.sum())})
    rows.sort(key=lambda r: str(r["run_id"]))
    ry = np.array([r["f_max_n"] for r in rows])
    rm = np.array([r["f_pred_n"] for r in rows])
    rc = np.array([r["held"] for r in rows], dtype=bool)
    run_metrics = score(ry, rm, np.array([r["f_std_n"] for r in rows]), cfg, rc)
    return (metrics, metric_reasons(metrics, data.y, mean, held), run_metrics,
            metric_reasons(run_metrics, ry, rm, rc), tuple(rows), int(data.y.size))


def _in_campaign(metrics: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """The model file's own figures (each split's test side, the pooled out-of-fold CV) under the
    names :data:`_EVAL_METRICS`, to set beside an evaluation."""
    out: dict[str, dict[str, Any]] = {}
    splits = metrics.get("splits")
    for kind, split in (splits.items() if isinstance(splits, Mapping) else ()):
        if isinstance(split, Mapping):
            out[f"{kind}_split"] = {k: split.get(k) for k in _EVAL_METRICS}
    cv = metrics.get("cv")
    pooled = cv.get("pooled") if isinstance(cv, Mapping) else None
    if isinstance(pooled, Mapping) and pooled:
        out["cv_pooled"] = {k: pooled.get(k) for k in _EVAL_METRICS}
    return out


def _evaluation_row(res: EvaluateResult) -> dict[str, Any]:
    """The evaluation's row of the ``evaluations`` table (the log fills in ``evaluated_ns``)."""
    def num(v: Any) -> float:
        return float(v) if isinstance(v, int | float) else math.nan

    m, r = res.metrics, res.run_metrics
    row: dict[str, Any] = {
        "model_id": res.model.model_id,
        "model_store": "" if res.model_store is None else str(res.model_store),
        "model_file": str(Path(res.model_path).expanduser().resolve()), "estimator": res.model.estimator,
        "features_hash": res.model.features_hash, "push_hash": res.model.push_hash,
        "n_runs": res.dataset.n_runs, "n_rows": res.n_rows, "n_shared_runs": res.n_shared_runs,
        "run_r2_moved": num(r["r2_moved"]), "run_mae_moved_n": num(r["mae_moved"]),
        "metrics_json": _json_text({k: v for k, v in res.as_dict().items() if k != "evaluated_ns"}),
        "workbench_version": str(package_versions().get("workbench", "")),
    }
    for k in _EVAL_METRICS:
        row[_EVAL_COLUMNS.get(k, k)] = int(m[k]) if k.startswith("n_") else num(m[k])
    return row


def _plain(v: Any) -> Any:
    """``v`` with NaN and infinities as None, numpy scalars as Python numbers (JSON-ready)."""
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_plain(x) for x in v]
    if hasattr(v, "item") and not isinstance(v, str | bytes):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v
