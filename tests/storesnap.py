"""Every table of a store as Arrow tables, to compare two stores made from the same inputs."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa

from workbench.store import TABLES, Store

TIME_OF_WRITE = ("ingested_at_ns",)
"""Columns that record when a row was written, not what was read: left out of comparisons."""

Snapshot = dict[tuple[str, str, str | None], pa.Table]


def snapshot(root: Path) -> Snapshot:
    """Every table of every committed unit, by (table, run id, config key or None)."""
    store = Store.open(root, readonly=True)
    out: Snapshot = {}
    keys: list[str | None] = [None, *store.feature_keys()]
    for key in keys:
        for run_id in store.run_ids(key):
            tables = store.manifest(run_id, key)["tables"]
            assert isinstance(tables, dict)
            for name in tables:
                if name in TABLES:
                    table = store.table(name, [run_id], scope_key=key)
                    out[(name, run_id, key)] = table.drop_columns(
                        [c for c in TIME_OF_WRITE if c in table.column_names])
    return out


def differences(a: Snapshot, b: Snapshot) -> list[str]:
    """What differs between two snapshots (empty when they hold the same tables and rows)."""
    diffs = [f"only in the first: {k}" for k in sorted(a.keys() - b.keys(), key=str)]
    diffs += [f"only in the second: {k}" for k in sorted(b.keys() - a.keys(), key=str)]
    diffs += [f"differs: {k} ({a[k].num_rows} vs {b[k].num_rows} rows)"
              for k in sorted(a.keys() & b.keys(), key=str) if not a[k].equals(b[k])]
    return diffs
