"""Rows of features-scope tables (obstacles, push_events) written into a store for the label tests."""

from __future__ import annotations

import pyarrow as pa

from workbench.store import TABLES, Store


def write_features_row(store: Store, run_id: str, table: str, key: str, **values: object) -> None:
    """One row of a features table for a run (``values`` for the columns that matter, filler elsewhere)."""
    row: dict[str, list[object]] = {}
    for col in TABLES[table].columns:
        if col.name in values:
            row[col.name] = [values[col.name]]
        elif col.name in ("run_id", "config_hash"):
            row[col.name] = [run_id if col.name == "run_id" else key]
        elif pa.types.is_string(col.type):
            row[col.name] = ["x"]
        elif pa.types.is_boolean(col.type):
            row[col.name] = [False]
        elif pa.types.is_integer(col.type):
            row[col.name] = [0]
        else:
            row[col.name] = [0.5]
    with store.begin_run(run_id, scope_key=key) as writer:
        writer.append(table, row)
        writer.commit()
