"""Model files: a fitted Pipeline with everything needed to reproduce and check it.

A model file is a pickle holding one dict: ``format``, ``format_version``, the
``meta`` record (the model's id, feature list, the scaler's mean and scale, target, delta, estimator,
configs and their hash, the hash of the training table, the feature config the inputs were computed
with, the feature version, the store snapshot's run ids, package versions, metrics) and the
``pipeline``. The same ``meta`` is written beside it as ``<file>.json`` for people and reports.
Pickles run code when loaded: load only model files you made or trust.

The model id is deterministic (:func:`model_id_for`): a hash of the training table
(:func:`table_hash`), the configs' hash and the estimator, so fitting the same data with the same
configs gives the same id (the fit time is ``created_ns``, not part of it). A file written before ids
were recorded gets its content hash as id.

The feature version ties a model to how its inputs were computed: the ``obstacles`` table version,
the dataset version and the feature config hash. :func:`load_model` refuses a file of another
format or feature version with an :class:`AnalysisError` that says what to do; the feature config
hash is checked against the data at prediction time.
"""

from __future__ import annotations

import hashlib
import json
import math
import pickle
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from workbench.analysis.dataset import DATASET_VERSION
from workbench.analysis.estimators import ESTIMATORS, predict_normal
from workbench.analysis.matrix import FloatArray
from workbench.core.errors import AnalysisError
from workbench.store import TABLES, write_bytes_atomic

__all__ = ["FEATURE_VERSION", "MODEL_FORMAT", "MODEL_FORMAT_VERSION", "PushabilityModel", "check_features",
           "load_model", "model_id_for", "save_model", "table_hash"]

MODEL_FORMAT: Final = "workbench-pushability-model"
MODEL_FORMAT_VERSION: Final = 1
FEATURE_VERSION: Final = f"obstacles.v{TABLES['obstacles'].version}+dataset.v{DATASET_VERSION}"
"""Version of the model inputs: a model trained under another one cannot be used."""


@dataclass(frozen=True)
class PushabilityModel:
    """A fitted model and its provenance.

    ``pipeline``: the scikit-learn Pipeline (StandardScaler, then the regressor). ``features``: the
    input columns in order; ``target``: the label column; ``features_hash`` / ``push_hash``: the
    feature and push configs of the training data; ``config``: the effective dataset and fit configs
    (``config_hash`` their hash); ``run_ids``: the runs trained on; ``metrics``: the evaluation
    (:meth:`Evaluation.as_dict`); ``skipped_runs``: run id -> why, for runs of the store left out
    because a stage failed on them (``metrics["dropped_runs"]`` lists every run left out, by
    reason); ``data_hash``: :func:`table_hash` of the training table; ``feature_config``: the
    feature config (``[features]`` and ``[frames]``, plain data) whose hash is ``features_hash``, so
    that features of new bags can be computed the same way (None when the store did not record it);
    ``model_id``: :func:`model_id_for` of the data and configs (set by the fit; :func:`save_model`
    uses the file's content hash when it is empty).
    """

    pipeline: Any
    estimator: str
    features: tuple[str, ...]
    target: str
    delta_n: float
    p_min: float
    features_hash: str
    push_hash: str
    config: Mapping[str, Any]
    config_hash: str
    run_ids: tuple[str, ...]
    versions: Mapping[str, str]
    metrics: Mapping[str, Any]
    skipped_runs: Mapping[str, str] = field(default_factory=dict)
    feature_version: str = FEATURE_VERSION
    created_ns: int = field(default_factory=time.time_ns)
    data_hash: str = ""
    feature_config: Mapping[str, Any] | None = None
    model_id: str = ""

    def predict(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Predictive mean and standard deviation (N) for features ``x`` (n, len(features))."""
        if x.ndim != 2 or x.shape[1] != len(self.features):
            raise AnalysisError(f"the model takes {len(self.features)} features "
                                f"({', '.join(self.features)}); got an array of shape {x.shape}")
        return predict_normal(self.pipeline, x)

    def meta(self) -> dict[str, Any]:
        """The JSON-ready record stored with the pipeline."""
        scaler = self.pipeline.named_steps.get("scaler") if hasattr(self.pipeline, "named_steps") else None
        scaler_doc = None
        if scaler is not None and hasattr(scaler, "mean_"):
            scaler_doc = {"mean": np.asarray(scaler.mean_).tolist(),
                          "scale": np.asarray(scaler.scale_).tolist()}
        return {
            "estimator": self.estimator, "features": list(self.features), "target": self.target,
            "delta_n": self.delta_n, "p_min": self.p_min, "features_hash": self.features_hash,
            "push_hash": self.push_hash, "feature_version": self.feature_version, "config": dict(self.config),
            "config_hash": self.config_hash, "run_ids": list(self.run_ids), "versions": dict(self.versions),
            "metrics": dict(self.metrics), "skipped_runs": dict(self.skipped_runs),
            "created_ns": self.created_ns, "scaler": scaler_doc, "model_id": self.model_id,
            "data_hash": self.data_hash,
            "feature_config": None if self.feature_config is None else dict(self.feature_config),
        }


def table_hash(table: pa.Table) -> str:
    """A hash of ``table``'s column names, types and values in row order (32 hex digits): equal for
    equal tables however they are chunked (NaN payloads and nulls are normalised)."""
    h = hashlib.sha256(f"rows={table.num_rows}\n".encode())
    for name, column in zip(table.column_names, table.columns, strict=True):
        kind = column.type
        h.update(f"\0{name}\0{kind}\0".encode())
        arr = column.combine_chunks()
        if pa.types.is_integer(kind) or pa.types.is_floating(kind) or pa.types.is_boolean(kind):
            h.update(np.asarray(arr.is_null().to_numpy(zero_copy_only=False), dtype=bool).tobytes())
            filled = pc.fill_null(arr, pa.scalar(False if pa.types.is_boolean(kind) else 0, kind))
            values = np.asarray(filled.to_numpy(zero_copy_only=False))
            if values.dtype.kind == "f":
                values = np.where(np.isnan(values), np.nan, values)
            h.update(values.tobytes())
        else:
            h.update(json.dumps(arr.to_pylist(), default=str, sort_keys=True).encode())
    return h.hexdigest()[:32]


def model_id_for(data_hash: str, config_hash: str, estimator: str) -> str:
    """The id of a model fitted by ``estimator`` on the table of ``data_hash`` with the configs of
    ``config_hash`` (16 hex digits): the same inputs give the same id, whenever they are fitted.
    The estimator's ``revision`` is part of it, so a release whose estimator computes something else
    from the same rows (run-level intervals, say) gives its models new ids."""
    spec = ESTIMATORS.get(estimator)
    doc = {"format_version": MODEL_FORMAT_VERSION, "feature_version": FEATURE_VERSION, "data": data_hash,
           "config": config_hash, "estimator": estimator, "revision": spec.revision if spec else 1}
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def save_model(model: PushabilityModel, path: Path) -> PushabilityModel:
    """Write ``model`` to ``path`` (and its metadata to ``<path>.json``) atomically; return it with
    ``model_id`` set (the model's own, else the file's content hash)."""
    path = Path(path)
    if not path.parent.is_dir():
        raise AnalysisError(f"cannot save the model to {path}: directory {path.parent} does not exist")
    meta = model.meta()
    data = pickle.dumps({"format": MODEL_FORMAT, "format_version": MODEL_FORMAT_VERSION, "meta": meta,
                         "pipeline": model.pipeline}, protocol=5)
    model_id = model.model_id or hashlib.sha256(data).hexdigest()[:16]
    _write_atomic(path, data)
    doc = _json_safe({"format": MODEL_FORMAT, "format_version": MODEL_FORMAT_VERSION, **meta,
                      "model_id": model_id})
    text = json.dumps(doc, indent=2, sort_keys=True, allow_nan=False, default=str) + "\n"
    _write_atomic(path.with_name(path.name + ".json"), text.encode())
    return _replace_id(model, model_id)


def _json_safe(value: Any) -> Any:
    """NaN and infinities become None, recursively (JSON has no NaN)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def _replace_id(model: PushabilityModel, model_id: str) -> PushabilityModel:
    from dataclasses import replace

    return replace(model, model_id=model_id)


def _write_atomic(path: Path, data: bytes) -> None:
    try:
        write_bytes_atomic(path, data)
    except OSError as err:
        raise AnalysisError(f"cannot write {path} ({err.strerror})") from err


def load_model(path: Path) -> PushabilityModel:
    """Read a model file; :class:`AnalysisError` when it is missing, not a model file, or of another
    format or feature version."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise AnalysisError(f"no model file {path}; fit one with 'workbench fit --out {path}'") from None
    except OSError as err:
        raise AnalysisError(f"cannot read the model file {path} ({err.strerror})") from err
    try:
        doc = pickle.loads(data)  # noqa: S301 - model files are trusted input (see the module docstring)
    except Exception as err:  # unpickling fails in many ways; all mean "not a model"
        raise AnalysisError(f"{path} is not a workbench model file ({type(err).__name__}: {err})") from err
    if not isinstance(doc, dict) or doc.get("format") != MODEL_FORMAT:
        raise AnalysisError(f"{path} is not a workbench model file (no {MODEL_FORMAT!r} marker)")
    if doc.get("format_version") != MODEL_FORMAT_VERSION:
        raise AnalysisError(f"{path} is a model file of format version {doc.get('format_version')}; this "
                            f"workbench reads version {MODEL_FORMAT_VERSION}: refit it with 'workbench fit'")
    meta = doc.get("meta")
    if not isinstance(meta, dict):
        raise AnalysisError(f"{path}: the model file has no metadata record; refit it with 'workbench fit'")
    found = meta.get("feature_version")
    if found != FEATURE_VERSION:
        raise AnalysisError(f"{path} was trained on feature version {found!r}, but this workbench computes "
                            f"{FEATURE_VERSION!r}; refit the model on a store ingested with this workbench "
                            "('workbench fit')")
    try:
        return PushabilityModel(
            pipeline=doc["pipeline"], estimator=str(meta["estimator"]), features=tuple(meta["features"]),
            target=str(meta["target"]), delta_n=float(meta["delta_n"]), p_min=float(meta["p_min"]),
            features_hash=str(meta["features_hash"]), push_hash=str(meta["push_hash"]),
            config=dict(meta["config"]), config_hash=str(meta["config_hash"]),
            run_ids=tuple(meta["run_ids"]), versions=dict(meta["versions"]), metrics=dict(meta["metrics"]),
            skipped_runs={str(k): str(v) for k, v in dict(meta.get("skipped_runs") or {}).items()},
            feature_version=str(found), created_ns=int(meta["created_ns"]),
            data_hash=str(meta.get("data_hash") or ""), feature_config=_feature_config(meta),
            model_id=str(meta.get("model_id") or hashlib.sha256(data).hexdigest()[:16]),
        )
    except (KeyError, TypeError, ValueError) as err:
        raise AnalysisError(f"{path}: the model's metadata is incomplete ({err}); refit it with "
                            "'workbench fit'") from err


def _feature_config(meta: Mapping[str, Any]) -> dict[str, Any] | None:
    found = meta.get("feature_config")
    return dict(found) if isinstance(found, Mapping) else None


def check_features(model: PushabilityModel, features_hash: str, run_ids: Sequence[str] = ()) -> None:
    """Raise :class:`AnalysisError` when data computed with feature config ``features_hash`` cannot be
    fed to ``model`` (another feature config than the one it was trained on)."""
    if features_hash != model.features_hash:
        which = f" of run {run_ids[0]!r}" if run_ids else ""
        raise AnalysisError(f"the features{which} were computed with feature config {features_hash!r}, but "
                            f"the model was trained on config {model.features_hash!r}; ingest with that "
                            "feature config or refit the model")
