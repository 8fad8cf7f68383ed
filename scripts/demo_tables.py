"""Digests of every table a demo folder holds, to show that a change left the demo's data unchanged.

    python scripts/demo_tables.py reports/demo > after.txt
    python scripts/demo_tables.py reports/demo --compare before.txt

One line per table: every store table (per config key: the ingest's tables and each feature config's),
the run labels as `workbench labels export` writes them, the dataset the model is fitted on, the
model's evaluation and the predictions of the fitted model on every run. Each line is
``name rows sha256``; a table's digest covers its schema and every value in run order, and leaves out
the columns that record when a row was written (``ingested_at_ns``, a label's ``updated_at_ns``, a
prediction's ``model_id``, which holds the fit time); the demo folder's path in a
text value reads as ``<demo>``, so demos made in two folders compare. Exit status 1 when ``--compare``
finds a table that differs or is gone (each one named on stderr); a table that is new is named too
but is not a difference.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa

TIME_OF_WRITE = ("ingested_at_ns", "updated_at_ns", "model_id")
"""Columns that say when a row was written (a model's id holds its fit time), not what it holds."""


def table_digest(table: pa.Table, folder: Path | None = None) -> str:
    """sha256 of a table's schema (names and types) and of each column's values, chunking ignored;
    ``folder`` in a text value is read as ``<demo>`` (so that two demo folders compare)."""
    h = hashlib.sha256()
    table = table.drop_columns([c for c in TIME_OF_WRITE if c in table.column_names])
    for field in table.schema:
        h.update(f"{field.name}:{field.type};".encode())
    for column in table.itercolumns():
        col = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
        if pa.types.is_integer(col.type) or pa.types.is_floating(col.type) or pa.types.is_boolean(col.type):
            values = col.to_numpy(zero_copy_only=False)
            h.update(np.ascontiguousarray(values).tobytes())
            h.update(np.asarray(col.is_null()).tobytes())
        else:
            text = json.dumps(col.to_pylist(), default=repr, sort_keys=True)
            if folder is not None:
                text = text.replace(str(folder.resolve()), "<demo>")
            h.update(text.encode())
    return h.hexdigest()


def digests(demo_dir: Path) -> dict[str, tuple[int, str]]:
    """``name -> (rows, digest)`` for every table of a demo folder."""
    from workbench.app.label import export_labels
    from workbench.store import TABLES, Store

    store_dir = demo_dir / "store"
    store = Store.open(store_dir, readonly=True)
    out: dict[str, tuple[int, str]] = {}
    for key in [None, *store.feature_keys()]:
        run_ids = sorted(store.run_ids(key))
        for name in sorted(TABLES):
            present = [r for r in run_ids if name in store.manifest(r, key)["tables"]]
            if not present:
                continue
            table = pa.concat_tables([store.table(name, [r], scope_key=key) for r in present],
                                     promote_options="default")
            out[f"store/{key or 'ingest'}/{name}"] = (table.num_rows, table_digest(table, demo_dir))
    labels, _ = export_labels(store_dir, "csv")
    import pyarrow.csv as pcsv

    label_rows = pcsv.read_csv(pa.py_buffer(labels.encode()))
    out["labels.csv"] = (label_rows.num_rows, table_digest(label_rows, demo_dir))
    state_file = demo_dir / "demo-state.json"
    if state_file.is_file():
        metrics = json.loads(state_file.read_text()).get("metrics", {})
        text = json.dumps(metrics, sort_keys=True)
        out["model-evaluation"] = (len(metrics), hashlib.sha256(text.encode()).hexdigest())
    model = demo_dir / "model.pkl"
    if model.is_file():
        from workbench.app.model import make_dataset, predict

        dataset = make_dataset(store_dir, compute_push=False).table
        out["dataset"] = (dataset.num_rows, table_digest(dataset))
        parts = [predict(store_dir, model, run_ids=[r], store_predictions=False).table
                 for r in sorted(store.run_ids())]
        scored = pa.concat_tables([p for p in parts if p.num_rows])
        out["predictions"] = (scored.num_rows, table_digest(scored))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("demo_dir", type=Path, help="a folder `workbench demo` wrote (bags/, store/, ...)")
    parser.add_argument("--compare", type=Path,
                        help="a file this script wrote before: exit 1 on a difference")
    args = parser.parse_args(argv)
    now = digests(args.demo_dir)
    lines = [f"{name} {rows} {digest}" for name, (rows, digest) in sorted(now.items())]
    print("\n".join(lines))
    if args.compare is None:
        return 0
    before = {}
    for line in args.compare.read_text().splitlines():
        name, rows, digest = line.split()
        before[name] = (int(rows), digest)
    problems = [f"only before: {n}" for n in sorted(before.keys() - now.keys())]
    for n in sorted(now.keys() - before.keys()):
        print(f"demo_tables: a new table: {n} ({now[n][0]} rows)", file=sys.stderr)
    problems += [f"differs: {n} ({before[n][0]} rows before, {now[n][0]} now)"
                 for n in sorted(before.keys() & now.keys()) if before[n] != now[n]]
    for p in problems:
        print(f"demo_tables: {p}", file=sys.stderr)
    print(f"demo_tables: {len(now)} tables compared, {len(problems)} differences", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
