"""The dataset, fit and predict use cases.

* :func:`make_dataset`: compute the push events the dataset needs (runs not done yet with its push
  config), then build the training table from the store; :func:`prepare_dataset` also writes it to
  a file and summarises it per run.
* :func:`fit_model`: build the dataset, fit and evaluate (both splits, grouped CV), save the model
  with its provenance (configs, store snapshot, package versions, metrics, runs left out).
* :func:`predict`: ingest new bags if given, then score every frame's target obstacle of the runs
  and store the predictions under the model's id.

One run's failure costs that run only: a run whose push detection or scoring raises is left out,
named with the reason in the result's ``skipped`` (and in the model file's ``skipped_runs``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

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
    predict_frames,
    save_model,
)
from workbench.app.config import DEFAULT_MODEL, IngestConfig
from workbench.app.faults import RUN_FAULTS, SkippedRun, fault_reason, skipped_from
from workbench.app.ingest import IngestResult, ingest
from workbench.app.provenance import package_versions
from workbench.app.push import compute_push_events, load_push_config, skipped_pushes
from workbench.core import AnalysisError, UsageError, config_hash, config_to_dict, load_config
from workbench.store import TABLES, Store, sql_list

__all__ = ["DEFAULT_MODEL", "DatasetResult", "FitResult", "ModelSetup", "PredictResult", "collinearity_note",
           "fit_model", "load_model_configs", "make_dataset", "predict", "prepare_dataset",
           "skipped_dataset_runs"]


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
    """What ``workbench dataset`` made: the training table and the file it was written to (if any)."""

    dataset: Dataset
    out: Path | None = None

    @property
    def skipped(self) -> tuple[SkippedRun, ...]:
        """Runs left out because a stage failed on them, with the reason."""
        return skipped_dataset_runs(self.dataset)

    def as_dict(self) -> dict[str, Any]:
        """The summary as plain data: counts, config hashes, the labels view, the file, runs left out."""
        ds = self.dataset
        return {"n_rows": ds.n_rows, "n_runs": ds.n_runs, "features_hash": ds.features_hash,
                "push_hash": ds.push_hash, "labels_view": ds.labels_view,
                "out": str(self.out) if self.out else None,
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
                    fmt: DatasetFormat = "parquet") -> DatasetResult:
    """Build the training table (:func:`make_dataset`) and, when ``out`` is given, write it there as
    ``fmt`` (parquet, csv or json)."""
    dataset = make_dataset(store_root, config)
    if out is not None:
        export_dataset(dataset.table, fmt, out)
    return DatasetResult(dataset, out)


@dataclass(frozen=True)
class FitResult:
    """What ``workbench fit`` made: the evaluation, the saved model (with its id) and the dataset."""

    evaluation: Evaluation
    model: PushabilityModel
    path: Path
    dataset: Dataset

    @property
    def skipped(self) -> tuple[SkippedRun, ...]:
        """Runs left out because a stage failed on them, with the reason."""
        return skipped_dataset_runs(self.dataset, "fit")

    @property
    def warnings(self) -> tuple[str, ...]:
        """Why the fit's numbers may mean little, one line each (the evaluation's ``warnings``)."""
        return self.evaluation.warnings

    def as_dict(self) -> dict[str, Any]:
        """The evaluation as plain data, with the model file, the model's id and the runs left out."""
        return {**self.evaluation.as_dict(), "model": str(self.path), "model_id": self.model.model_id,
                "skipped": [s.as_dict() for s in self.skipped]}


def collinearity_note(coefs: Mapping[str, Any]) -> str:
    """A warning line naming the features whose VIF exceeds the collinearity threshold ('' if none).

    ``coefs`` maps feature names to :class:`~workbench.analysis.Coefficient` objects or to their
    ``as_dict()`` form."""
    vifs = {name: (c.get("vif") if isinstance(c, Mapping) else getattr(c, "vif", None))
            for name, c in coefs.items()}
    text = collinearity_warning(vifs, VIF_COLLINEAR)
    return f"  note: {text}" if text else ""


def fit_model(store_root: Path, setup: ModelSetup | None = None, out: Path = DEFAULT_MODEL) -> FitResult:
    """Build the dataset, fit and evaluate the model, save it to ``out``."""
    cfg = setup or ModelSetup()
    fit_cfg = cfg.model
    dataset = make_dataset(store_root, cfg.dataset)
    data = matrices(dataset.table, fit_cfg.features, fit_cfg.target)
    if data.x.shape[0] < 2:
        raise AnalysisError(f"the dataset has {data.x.shape[0]} usable row(s) (rows with NaN features are "
                            "left out); ingest more runs")
    pipeline, evaluation = fit_and_evaluate(data, fit_cfg)
    model = PushabilityModel(
        pipeline=pipeline, estimator=fit_cfg.estimator, features=tuple(fit_cfg.features),
        target=fit_cfg.target,
        delta_n=fit_cfg.delta_n, p_min=fit_cfg.p_min, features_hash=dataset.features_hash,
        push_hash=dataset.push_hash, config=config_to_dict(cfg), config_hash=config_hash(cfg),
        run_ids=dataset.run_ids, versions=package_versions(),
        metrics={**evaluation.as_dict(), "dropped_runs": {k: list(v) for k, v in dataset.dropped.items()}},
        skipped_runs=dict(dataset.skipped),
    )
    saved = save_model(model, Path(out))
    return FitResult(evaluation, saved, Path(out), dataset)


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


def predict(store_root: Path, model_path: Path = DEFAULT_MODEL, *, paths: Sequence[Path] = (),
            run_ids: Sequence[str] = (), ingest_config: IngestConfig | None = None, jobs: int = 1,
            store_predictions: bool = True) -> PredictResult:
    """Score the target obstacle of every frame of the runs (``run_ids`` plus the bags ``paths``,
    ingested first when they are not in the store yet).

    Predictions are stored as each run's ``predictions`` under the model's id (replacing earlier
    ones of the same model) unless ``store_predictions`` is False. A bag that cannot be ingested, or
    a run whose scoring or storing fails, is skipped (``skipped`` says why) and the others go on; an
    :class:`AnalysisError` when no bag given could be ingested and no run id was given.
    """
    if not paths and not run_ids:
        raise UsageError("give bags to score or --runs with run ids of the store")
    model = load_model(model_path)
    results: tuple[IngestResult, ...] = ()
    ids = list(run_ids)
    skipped: dict[str, str] = {}
    if paths:
        results = tuple(ingest(list(paths), store_root, ingest_config or IngestConfig(), jobs=jobs))
        failed = [r for r in results if r.run_id is None]
        if failed and len(failed) == len(results) and not ids:
            raise AnalysisError(f"cannot score {failed[0].path}: {failed[0].message}")
        skipped.update({str(r.path): f"not ingested: {r.message}" for r in failed})
        ids += [r.run_id for r in results if r.run_id is not None and r.run_id not in ids]
    store = Store.open(store_root, readonly=not store_predictions)
    ids = store.resolve_runs(ids)  # ids, id prefixes, bag names, paths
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
