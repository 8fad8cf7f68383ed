"""Read-side use cases over a store: list runs and models, run SQL, export a table."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Literal, cast

import pyarrow as pa

from workbench.core import format_for
from workbench.store import MODELS_TABLE, RUN_NAMES_VIEW, Store

__all__ = ["export_table", "list_models", "list_runs", "run_query"]

ExportKind = Literal["parquet", "csv", "json"]

_MODEL_COLUMNS = ("model_id", "fitted", "created", "estimator", "n_runs", "n_rows", "split", "r2", "mae_n",
                  "rmse_n", "features_hash", "file")

RUN_COLUMNS = ("run_id", "source_path", "format", "duration_s", "n_frames", "n_wrench",
               "n_messages_read", "n_messages_announced", "health")


def list_runs(store_root: Path, *, short_ids: bool = False) -> pa.Table:
    """The ``runs`` table, one row per committed run, oldest ingest first: the run id, the bag name
    (``name``), where it came from, its extent and health.

    With ``short_ids`` the first column is ``id``, the run id's first
    :data:`~workbench.store.SHORT_ID_LENGTH` characters (enough to name the run in every command),
    instead of the full ``run_id``."""
    store = Store.open(store_root, readonly=True)
    first = "n.short_id AS id" if short_ids else "r.run_id"
    cols = ", ".join(f"r.{c}" for c in RUN_COLUMNS[1:])
    return store.query(f"SELECT {first}, n.name, {cols}, r.warnings FROM runs r JOIN {RUN_NAMES_VIEW} n "
                       "USING (run_id) ORDER BY r.ingested_at_ns, r.run_id")


def run_query(store_root: Path, sql: str, *, allow_write: bool = False) -> pa.Table:
    """Run DuckDB SQL over the store's tables (each table is a view by its name).

    Read-only unless ``allow_write`` (see :meth:`Store.query`): statements that write, attach,
    install or read outside the store raise a :class:`StoreError` subclass with exit code 2."""
    return Store.open(store_root, readonly=True).query(sql, allow_write=allow_write)


def list_models(store_root: Path, *, full: bool = False) -> pa.Table:
    """The store's model registry (the ``models`` table), the latest model first: id, when it was last
    and first fitted (local time), estimator, runs and frames, the headline split's metrics (NaN as
    null), the feature config and the file. With ``full`` every column except the configs and
    metrics documents, times as ``*_ns``."""
    rows = Store.open(store_root, readonly=True).table(MODELS_TABLE).to_pylist()
    for row in rows:
        for key in ("r2", "mae_n", "rmse_n"):
            if isinstance(row[key], float) and not math.isfinite(row[key]):
                row[key] = None
    if full:
        keep = [c for c in (rows[0] if rows else {}) if c not in ("config_json", "metrics_json")]
        return pa.Table.from_pylist([{k: r[k] for k in keep} for r in rows])
    shown = [{**r, "fitted": _local_time(int(r["fitted_ns"])), "created": _local_time(int(r["created_ns"]))}
             for r in rows]
    return pa.Table.from_pylist([{k: r[k] for k in _MODEL_COLUMNS} for r in shown],
                                schema=_model_listing_schema())


def _model_listing_schema() -> pa.Schema:
    kinds = {"n_runs": pa.int64(), "n_rows": pa.int64(), "r2": pa.float64(), "mae_n": pa.float64(),
             "rmse_n": pa.float64()}
    return pa.schema([pa.field(c, kinds.get(c, pa.string())) for c in _MODEL_COLUMNS])


def _local_time(ns: int) -> str:
    return time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(ns / 1e9))


def export_table(store_root: Path, table: str, fmt: ExportKind | None, out: Path, *,
                 runs: Sequence[str] = ()) -> int:
    """Write one table to ``out`` (only the rows of ``runs`` when given: run ids, id prefixes, bag
    names or paths, see :meth:`Store.resolve_runs`) as ``fmt`` (None: the format ``out``'s suffix
    names, see :func:`~workbench.core.format_for`); returns the number of rows."""
    kind = cast("ExportKind", format_for(out, fmt))
    store = Store.open(store_root, readonly=True)
    run_ids = store.resolve_runs(runs) if runs else None
    return store.export(table, kind, out, run_ids=run_ids)
