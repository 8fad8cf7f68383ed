"""Read-side use cases over a store: list runs, run SQL, export a table."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import pyarrow as pa

from workbench.store import Store

__all__ = ["export_table", "list_runs", "run_query"]

RUN_COLUMNS = ("run_id", "source_path", "format", "duration_s", "n_frames", "n_wrench",
               "n_messages_read", "n_messages_announced", "health")


def list_runs(store_root: Path) -> pa.Table:
    """The ``runs`` table, one row per committed run, oldest ingest first."""
    store = Store.open(store_root, readonly=True)
    cols = ", ".join(RUN_COLUMNS)
    return store.query(f"SELECT {cols}, warnings FROM runs ORDER BY ingested_at_ns, run_id")


def run_query(store_root: Path, sql: str, *, allow_write: bool = False) -> pa.Table:
    """Run DuckDB SQL over the store's tables (each table is a view by its name).

    Read-only unless ``allow_write`` (see :meth:`Store.query`): statements that write, attach,
    install or read outside the store raise a :class:`StoreError` subclass with exit code 2."""
    return Store.open(store_root, readonly=True).query(sql, allow_write=allow_write)


def export_table(store_root: Path, table: str, fmt: Literal["parquet", "csv", "json"], out: Path) -> int:
    """Write one table to ``out``; returns the number of rows."""
    return Store.open(store_root, readonly=True).export(table, fmt, out)
