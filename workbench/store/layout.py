"""The on-disk layout of a store: every path template lives here and nowhere else.

::

    <root>/store.json                          store marker: format, schema_version, created_ns
    <root>/runs/<run_id>/                      one committed run (exists iff the directory exists)
        manifest.json                          run_id, schema_version, tables, provenance
        <table>.parquet                        one file per run-scope table
    <root>/features/<config_hash>/<run_id>/    derived tables for one feature config, same structure
    <root>/staging/<stem>[.old|.deleted]       in-progress writes; units being replaced or deleted
    <root>/staging/<run_id>/parts/<index>/     the tables of one part of a run being written by parts
    <root>/locks/<stem>.lock                   flock held while <stem> is written, replaced or deleted
    <root>/inputs.sqlite                       (realpath, size, mtime_ns) -> run_id cache
    <root>/labels.sqlite                       append-only label events (see workbench.store.labels)
    <root>/models/<model_id>.pkl               a registered model (its metadata beside it: .pkl.json)
    <root>/models/<model_id>.parquet           its row of the models table (written last)
    <root>/evaluations/<model_id>.parquet      the latest evaluation of a model on this store's runs

``<stem>`` names one writable unit: ``<run_id>`` for a run, ``<run_id>@<config_hash>`` for the
features of a run under one config. The staging directory of a unit is named after its stem, so a
sweeper can tell from the lock whether its owner is still alive.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Final

from workbench.core.errors import StoreError

__all__ = [
    "LAYOUT",
    "MANIFEST_FILE",
    "STORE_FILE",
    "check_name",
    "damaged_path",
    "evaluation_row_file",
    "evaluations_dir",
    "features_dir",
    "features_run_dir",
    "inputs_db",
    "labels_db",
    "lock_path",
    "locks_dir",
    "manifest_path",
    "model_file",
    "model_row_file",
    "models_dir",
    "part_path",
    "parts_path",
    "run_dir",
    "runs_dir",
    "staging_dir",
    "staging_path",
    "stem_of",
    "store_table_glob",
    "table_file",
    "table_glob",
    "unit_dir",
]

STORE_FILE: Final = "store.json"
MANIFEST_FILE: Final = "manifest.json"

LAYOUT: Final[dict[str, tuple[str, str]]] = {
    "store": ("store.json", "store marker: {format: 'workbench-store', schema_version, created_ns}; "
                            "written atomically when the store is created"),
    "run": ("runs/{run_id}/", "one committed run; it exists iff the directory exists (renamed into "
                              "place atomically)"),
    "features_run": ("features/{config_hash}/{run_id}/", "the features-scope tables of one run computed "
                                                         "with one feature config, committed the same way"),
    "manifest": ("{unit}/manifest.json", "run_id, scope, scope_key, schema_version, tables {name: {file, "
                                         "rows, table_version}}, provenance (free JSON from the caller)"),
    "table": ("{unit}/{table}.parquet", "one Parquet file per table (empty with the schema when the run "
                                        "has no rows)"),
    "staging": ("staging/{stem}", "an in-progress write; removed on abort; swept when the store is opened "
                                  "for writing and the unit's lock is free (its writer died)"),
    "staging_part": ("staging/{stem}/parts/{index}/", "the tables of one part of a run written by parts (a "
                                                      "chunk range of a large bag read by its own task); "
                                                      "merged into the run and removed before its commit, "
                                                      "swept with the staging directory it is in"),
    "staging_old": ("staging/{stem}.old", "a unit being replaced (where directories cannot be exchanged "
                                          "atomically); put back by the sweeper if the replace died"),
    "staging_deleted": ("staging/{stem}.deleted", "a unit being deleted, awaiting removal"),
    "damaged": ("damaged/{stem}.{ns}/", "a damaged unit set aside by 'workbench check --repair' before it "
                                        "is computed again (kept for inspection; delete it at will)"),
    "lock": ("locks/{stem}.lock", "fcntl.flock lock held while a unit is written, replaced or deleted"),
    "inputs": ("inputs.sqlite", "cache (realpath, size_bytes, mtime_ns) -> run_id so re-ingest can skip "
                                "hashing; safe with concurrent writers"),
    "labels": ("labels.sqlite", "append-only label events (SQLite in WAL mode, one transaction per write, "
                                "safe with concurrent writers); the current label of a run is its latest "
                                "event per field"),
    "model": ("models/{model_id}.pkl", "a model registered by 'workbench fit' (a pickle, written atomically; "
                                       "its metadata as JSON beside it in {model_id}.pkl.json)"),
    "model_row": ("models/{model_id}.parquet", "the model's row of the models table, written after its file "
                                               "(a model is registered iff this exists); replaced when the "
                                               "same data and configs are fitted again"),
    "evaluation_row": ("evaluations/{model_id}.parquet", "the evaluations table's row of a model scored "
                                                         "on this store's runs by 'workbench evaluate' "
                                                         "(replaced when it is evaluated again)"),
}
"""Template and meaning of each path, relative to the store root (written into ``store.v1.json``)."""

_RESERVED = (".old", ".deleted", ".lock")
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]{0,199}")


def check_name(kind: str, value: str) -> str:
    """Return ``value`` if it is safe as one path component (letters, digits, ``_ . -``), else raise."""
    if not isinstance(value, str) or not _NAME.fullmatch(value) or value.endswith(_RESERVED):
        msg = (f"{kind} {value!r} cannot name a store directory: use 1 to 200 letters, digits, '_', '.' "
               f"or '-', not starting with '.' or '-' nor ending with {', '.join(_RESERVED)}")
        raise StoreError(msg)
    return value


def stem_of(run_id: str, scope_key: str | None) -> str:
    """The name shared by a unit's lock and staging directory."""
    check_name("run id", run_id)
    if scope_key is None:
        return run_id
    return f"{run_id}@{check_name('config hash', scope_key)}"


def runs_dir(root: Path) -> Path:
    return root / "runs"


def features_dir(root: Path) -> Path:
    return root / "features"


def staging_dir(root: Path) -> Path:
    return root / "staging"


def locks_dir(root: Path) -> Path:
    return root / "locks"


def inputs_db(root: Path) -> Path:
    return root / "inputs.sqlite"


def labels_db(root: Path) -> Path:
    return root / "labels.sqlite"


def models_dir(root: Path) -> Path:
    return root / "models"


def model_file(root: Path, model_id: str) -> Path:
    return models_dir(root) / f"{check_name('model id', model_id)}.pkl"


def model_row_file(root: Path, model_id: str) -> Path:
    return models_dir(root) / f"{check_name('model id', model_id)}.parquet"


def evaluations_dir(root: Path) -> Path:
    return root / "evaluations"


def evaluation_row_file(root: Path, model_id: str) -> Path:
    return evaluations_dir(root) / f"{check_name('model id', model_id)}.parquet"


def run_dir(root: Path, run_id: str) -> Path:
    return runs_dir(root) / check_name("run id", run_id)


def features_run_dir(root: Path, config_hash: str, run_id: str) -> Path:
    return features_dir(root) / check_name("config hash", config_hash) / check_name("run id", run_id)


def unit_dir(root: Path, run_id: str, scope_key: str | None) -> Path:
    """``runs/<run_id>`` when ``scope_key`` is None, else ``features/<scope_key>/<run_id>``."""
    if scope_key is None:
        return run_dir(root, run_id)
    return features_run_dir(root, scope_key, run_id)


def manifest_path(unit: Path) -> Path:
    return unit / MANIFEST_FILE


def table_file(unit: Path, table: str) -> Path:
    return unit / f"{table}.parquet"


def parts_path(staging: Path) -> Path:
    """``staging/<stem>/parts``: where the parts of a run being written by parts live until its commit."""
    return staging / "parts"


def part_path(staging: Path, index: int) -> Path:
    """``staging/<stem>/parts/<index>`` (index zero-padded, so that names sort in part order)."""
    return parts_path(staging) / f"{index:06d}"


def damaged_path(root: Path, stem: str, ns: int) -> Path:
    return root / "damaged" / f"{stem}.{ns}"


def lock_path(root: Path, stem: str) -> Path:
    return locks_dir(root) / f"{stem}.lock"


def staging_path(root: Path, stem: str, suffix: str = "") -> Path:
    """``staging/<stem>`` (a write in progress) or ``staging/<stem>.<suffix>``."""
    return staging_dir(root) / (f"{stem}.{suffix}" if suffix else stem)


def store_table_glob(root: Path, table: str) -> str:
    """Glob over the row files of a store-scope table (``models/*.parquet``)."""
    return str(root / table / "*.parquet")


def table_glob(root: Path, table: str, *, features: bool) -> str:
    """Glob over the committed files of ``table`` (all runs; for features tables all config hashes)."""
    base = features_dir(root) / "*" / "*" if features else runs_dir(root) / "*"
    return str(base / f"{table}.parquet")
