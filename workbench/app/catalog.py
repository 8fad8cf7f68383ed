"""Read-side use cases over a store: list runs, run SQL, export a table."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import pyarrow as pa

from workbench.store import RUN_NAMES_VIEW, Store

__all__ = ["export_table", "list_runs", "run_query"]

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


def export_table(store_root: Path, table: str, fmt: Literal["parquet", "csv", "json"], out: Path, *,
                 runs: Sequence[str] = ()) -> int:
    """Write one table to ``out`` (only the rows of ``runs`` when given: run ids, id prefixes, bag
    names or paths, see :meth:`Store.resolve_runs`); returns the number of rows."""
    store = Store.open(store_root, readonly=True)
    run_ids = store.resolve_runs(runs) if runs else None
    return store.export(table, fmt, out, run_ids=run_ids)
