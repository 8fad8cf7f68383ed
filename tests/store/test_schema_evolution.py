"""A column added in a later version of a table reads as null from units stored in the earlier one.

``tf.frames_before`` came with tf version 2: a run written before it (tf version 1, the column absent
from its file) stays readable through ``Store.table`` and the query views, next to runs that have it;
a table version with columns other than added nullable ones is still refused.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from workbench.core import StoreError
from workbench.store import TABLES, Column, Store, TableSchema

Rows = Callable[..., tuple[dict[str, object], pa.Table]]


def _run_with_tf(store: Store, rows: Callable[..., tuple[dict[str, object], pa.Table]], run_id: str,
                 n: int = 6) -> pa.Table:
    given, want = rows("tf", n, run_id=run_id)
    with store.begin_run(run_id) as writer:
        writer.append("tf", given)
        writer.commit()
    return want


def _as_version_1(root: Path, run_id: str) -> None:
    """Rewrite a run's tf as an older workbench wrote it: no frames_before, table version 1."""
    unit = root / "runs" / run_id
    pq.write_table(pq.read_table(unit / "tf.parquet").drop_columns(["frames_before"]), unit / "tf.parquet")
    manifest = json.loads((unit / "manifest.json").read_text())
    manifest["tables"]["tf"]["table_version"] = 1
    (unit / "manifest.json").write_text(json.dumps(manifest))


def test_a_run_stored_before_a_column_existed_reads_it_as_null(store: Store, rows: Rows) -> None:
    old = _run_with_tf(store, rows, "run-old")
    new = _run_with_tf(store, rows, "run-new")
    _as_version_1(store.root, "run-old")
    reopened = Store.open(store.root)
    got = reopened.table("tf", ["run-old"])
    assert got.schema == TABLES["tf"].schema
    assert got.column("frames_before").null_count == got.num_rows == old.num_rows
    assert got.drop_columns(["frames_before"]).equals(old.drop_columns(["frames_before"]))
    assert reopened.table("tf", ["run-new"]).equals(new)
    counts = reopened.query("SELECT run_id, count(*) AS n, count(frames_before) AS known FROM tf "
                            "GROUP BY run_id ORDER BY run_id").to_pylist()
    known = 6 - new.column("frames_before").null_count
    assert 0 < known < 6  # the new run's rows hold values and nulls
    assert counts == [{"run_id": "run-new", "n": 6, "known": known},
                      {"run_id": "run-old", "n": 6, "known": 0}]


def test_a_store_whose_every_run_predates_the_column_still_queries(store: Store, rows: Rows) -> None:
    _run_with_tf(store, rows, "run-old")
    _as_version_1(store.root, "run-old")
    rows = Store.open(store.root).query("SELECT frames_before, parent_frame FROM tf").to_pylist()
    assert len(rows) == 6
    assert {r["frames_before"] for r in rows} == {None}


def test_a_table_version_newer_than_this_workbench_reads_is_refused(store: Store, rows: Rows) -> None:
    _run_with_tf(store, rows, "run-a")
    unit = store.root / "runs" / "run-a"
    manifest = json.loads((unit / "manifest.json").read_text())
    manifest["tables"]["tf"]["table_version"] = 3  # newer than this workbench reads
    (unit / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(StoreError, match="table 'tf' in version 3, but this workbench reads version 2"):
        Store.open(store.root).table("tf", ["run-a"])


def test_an_added_column_must_be_nullable_and_not_newer_than_its_table() -> None:
    with pytest.raises(ValueError, match="must be nullable"):
        TableSchema("t", 2, "", "run", (Column("a", pa.int32(), ""), Column("b", pa.int32(), "", since=2)))
    with pytest.raises(ValueError, match="must be nullable"):
        TableSchema("t", 1, "", "run", (Column("b", pa.int32(), "", nullable=True, since=2),))


def test_an_older_version_that_changed_more_than_adding_columns_is_still_refused() -> None:
    """replays version 2 declares no column added ``since`` it: a version 1 unit is refused by name."""
    assert TABLES["replays"].version == 2
    assert not TABLES["replays"].readable_from(1)
    assert TABLES["tf"].readable_from(1)
    assert not TABLES["tf"].readable_from(0)
    assert not TABLES["tf"].readable_from(True)
