"""Opening stores, reading committed runs back, DuckDB views, export, deletion and the input cache."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import sqlite3
import subprocess
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from workbench.core.errors import StoreError
from workbench.store import STORE_SCHEMA_VERSION, TABLES, InputKey, Store, tables_in_scope

RUN_TABLES = [t.name for t in tables_in_scope("run")]


def write_run(store: Store, rows, run_id: str = "run-a", tables=("runs", "wrench", "frames"), n: int = 7,
              seed: int = 0) -> dict[str, pa.Table]:
    expected = {}
    with store.begin_run(run_id) as writer:
        for name in tables:
            given, want = rows(name, n, run_id=run_id, seed=seed)
            writer.append(name, given)
            expected[name] = want
        writer.set_provenance(config={"voxel_m": 0.05}, inputs=["a.bag"])
        writer.commit()
    return expected


def column_types(table: pa.Table) -> dict[str, pa.DataType]:
    return {f.name: f.type for f in table.schema}


def test_a_new_store_has_no_runs_and_every_view_is_empty_with_the_schema_types(store):
    assert store.run_ids() == []
    for name, schema in TABLES.items():
        result = store.query(f"SELECT * FROM {name}")
        assert result.num_rows == 0
        assert column_types(result) == column_types(schema.empty())


@pytest.mark.parametrize("name", RUN_TABLES)
def test_a_committed_run_reads_back_with_identical_values_and_types(store, rows, name):
    given, want = rows(name, 11)
    with store.begin_run("run-a") as writer:
        writer.append(name, given)
        writer.commit()

    got = store.table(name)
    assert got.schema.equals(TABLES[name].schema)
    assert got.equals(want)
    queried = store.query(f"SELECT * FROM {name}")
    assert column_types(queried) == column_types(want)
    assert queried.to_pylist() == want.to_pylist()


def test_tables_never_appended_read_as_empty_tables_with_the_schema(store, rows):
    write_run(store, rows, tables=("wrench",))
    manifest = store.manifest("run-a")
    assert set(manifest["tables"]) == set(RUN_TABLES)
    assert manifest["tables"]["tf"]["rows"] == 0
    assert manifest["tables"]["wrench"]["rows"] == 7
    for name in ("tf", "poses", "clouds", "runs"):
        assert store.table(name).schema.equals(TABLES[name].schema)
        assert store.table(name).num_rows == 0
    assert pq.read_schema(store.root / "runs" / "run-a" / "tf.parquet").equals(TABLES["tf"].schema)


def test_the_manifest_records_schema_versions_and_provenance(store, rows):
    write_run(store, rows)
    manifest = store.manifest("run-a")
    assert manifest["run_id"] == "run-a"
    assert manifest["schema_version"] == STORE_SCHEMA_VERSION
    assert manifest["tables"]["wrench"] == {"file": "wrench.parquet", "rows": 7,
                                            "table_version": TABLES["wrench"].version}
    assert manifest["provenance"] == {"config": {"voxel_m": 0.05}, "inputs": ["a.bag"]}


def test_rows_of_several_runs_come_run_by_run_and_can_be_picked(store, rows):
    a = write_run(store, rows, "run-a", seed=1)
    b = write_run(store, rows, "run-b", seed=2)
    assert store.run_ids() == ["run-a", "run-b"]
    assert store.table("wrench").equals(pa.concat_tables([a["wrench"], b["wrench"]]))
    assert store.table("wrench", ["run-b"]).equals(b["wrench"])
    counts = store.query("SELECT run_id, count(*) AS n FROM wrench GROUP BY run_id ORDER BY run_id")
    assert counts.to_pylist() == [{"run_id": "run-a", "n": 7}, {"run_id": "run-b", "n": 7}]


def test_asking_for_a_run_that_is_not_there_names_it(store, rows):
    write_run(store, rows)
    with pytest.raises(StoreError, match="no run 'run-x'"):
        store.table("wrench", ["run-x"])
    with pytest.raises(StoreError, match="no run 'run-x'"):
        store.manifest("run-x")
    with pytest.raises(StoreError, match="unknown table 'wrenches'"):
        store.table("wrenches")


def test_features_are_stored_per_config_hash_and_viewed_across_configs(store, rows):
    write_run(store, rows)
    expected = {}
    for key in ("cfg1", "cfg2"):
        given, want = rows("obstacles", 5, config_hash=key, seed=len(key))
        del given["config_hash"]  # filled in from the scope key
        with store.begin_run("run-a", scope_key=key) as writer:
            writer.append("obstacles", given)
            writer.commit()
        expected[key] = want

    assert store.feature_keys() == ["cfg1", "cfg2"]
    assert store.run_ids("cfg1") == ["run-a"]
    assert store.has_run("run-a", "cfg2")
    assert store.table("obstacles", scope_key="cfg2").equals(expected["cfg2"])
    assert store.table("obstacles").num_rows == 10
    per_config = store.query("SELECT config_hash, count(*) AS n FROM obstacles GROUP BY ALL ORDER BY 1")
    assert per_config.to_pylist() == [{"config_hash": "cfg1", "n": 5}, {"config_hash": "cfg2", "n": 5}]
    assert set(store.manifest("run-a", "cfg1")["tables"]) == {"obstacles"}


def test_views_see_runs_committed_after_the_store_was_opened(store, rows):
    assert store.query("SELECT count(*) AS n FROM wrench").to_pylist() == [{"n": 0}]
    write_run(store, rows)
    assert store.query("SELECT count(*) AS n FROM wrench").to_pylist() == [{"n": 7}]


def test_bad_sql_raises_a_store_error_with_duckdbs_message_on_one_line(store):
    with pytest.raises(StoreError, match="Catalog Error: Table with name nope does not exist") as info:
        store.query("SELECT * FROM nope")
    assert "\n" not in str(info.value)
    with pytest.raises(StoreError, match="syntax error"):
        store.query("SELEC 1")


# -- opening -------------------------------------------------------------------------------------


def test_opening_a_missing_store_says_how_to_make_one(tmp_path):
    with pytest.raises(StoreError, match=r"no store at .*run 'workbench ingest' first or pass --store"):
        Store.open(tmp_path / "nowhere")
    assert not (tmp_path / "nowhere").exists()


def test_creating_a_store_writes_its_marker_and_reopening_finds_the_runs(tmp_path, rows):
    root = tmp_path / "new" / "store"
    write_run(Store.open(root, create=True), rows)
    marker = json.loads((root / "store.json").read_text())
    assert marker["format"] == "workbench-store"
    assert marker["schema_version"] == STORE_SCHEMA_VERSION
    assert Store.open(root).run_ids() == ["run-a"]
    assert Store.open(root, create=True).run_ids() == ["run-a"]


@pytest.mark.parametrize(("found", "hint"), [(STORE_SCHEMA_VERSION + 1, "upgrade the workbench"),
                                             (0, "re-ingest the bags into a new store")])
def test_a_store_of_another_schema_version_is_refused_with_an_upgrade_hint(tmp_path, found, hint):
    root = tmp_path / "store"
    Store.open(root, create=True)
    marker = root / "store.json"
    doc = json.loads(marker.read_text())
    doc["schema_version"] = found
    marker.write_text(json.dumps(doc))
    with pytest.raises(StoreError, match=f"schema version {found}.*{hint}"):
        Store.open(root)


def test_a_directory_that_is_not_a_store_is_refused(tmp_path):
    (tmp_path / "data.csv").write_text("x\n")
    with pytest.raises(StoreError, match="is not a workbench store"):
        Store.open(tmp_path)
    with pytest.raises(StoreError, match=r"is not empty and has no store\.json"):
        Store.open(tmp_path, create=True)
    (tmp_path / "store.json").write_text('{"format": "something-else"}')
    with pytest.raises(StoreError, match="is not a workbench store"):
        Store.open(tmp_path)


def test_a_store_path_that_is_a_file_is_refused(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(StoreError, match="is not a directory"):
        Store.open(tmp_path / "file", create=True)
    with pytest.raises(StoreError, match="cannot create a store"):
        Store.open(tmp_path / "file" / "store", create=True)


@contextlib.contextmanager
def unwritable(dirs: list[Path]) -> Iterator[None]:
    """Make ``dirs`` unwritable: chmod for a normal user, the immutable attribute for root."""
    if os.geteuid() != 0:
        for d in dirs:
            d.chmod(0o555)
        undo = [["chmod", "755", str(d)] for d in dirs]
    else:
        done = subprocess.run(["chattr", "+i", *map(str, dirs)], capture_output=True, check=False)
        undo = [["chattr", "-i", *map(str, dirs)]]
        if done.returncode != 0:
            subprocess.run(undo[0], capture_output=True, check=False)
            pytest.skip("running as root and chattr +i is not permitted: cannot make a directory unwritable")
    try:
        yield
    finally:
        for cmd in undo:
            subprocess.run(cmd, capture_output=True, check=True)


def test_an_unwritable_store_is_refused_unless_opened_read_only(tmp_path, rows):
    root = tmp_path / "store"
    write_run(Store.open(root, create=True), rows)
    with unwritable([root, *(d for d in root.iterdir() if d.is_dir())]):
        with pytest.raises(StoreError, match="is not writable"):
            Store.open(root)
        assert Store.open(root, readonly=True).table("wrench").num_rows == 7


def test_a_store_opened_read_only_can_be_read_but_not_written(store, rows):
    write_run(store, rows)
    reader = Store.open(store.root, readonly=True)
    assert reader.table("wrench").num_rows == 7
    with pytest.raises(StoreError, match="opened read-only"):
        reader.begin_run("run-b")
    with pytest.raises(StoreError, match="opened read-only"):
        reader.delete_run("run-a")


# -- export --------------------------------------------------------------------------------------


def test_export_to_parquet_keeps_values_and_schema(store, rows, tmp_path):
    want = write_run(store, rows)["wrench"]
    n = store.export("wrench", "parquet", tmp_path / "wrench.parquet")
    assert n == 7
    assert pq.read_table(tmp_path / "wrench.parquet").equals(want)


def test_export_to_csv_has_a_header_and_round_trips_values(store, rows, tmp_path):
    want = write_run(store, rows)
    assert store.export("wrench", "csv", tmp_path / "wrench.csv") == 7
    with (tmp_path / "wrench.csv").open(newline="") as fh:
        got = list(csv.DictReader(fh))
    assert list(got[0]) == TABLES["wrench"].column_names
    assert [float(r["fx"]) for r in got] == want["wrench"].column("fx").to_pylist()
    assert [int(r["stamp_ns"]) for r in got] == want["wrench"].column("stamp_ns").to_pylist()

    store.export("runs", "csv", tmp_path / "runs.csv")
    with (tmp_path / "runs.csv").open(newline="") as fh:
        runs = list(csv.DictReader(fh))
    assert [json.loads(r["warnings"]) for r in runs] == want["runs"].column("warnings").to_pylist()
    assert [r["storage"] or None for r in runs] == want["runs"].column("storage").to_pylist()


def test_export_to_json_is_one_array_of_row_objects_with_nulls(store, rows, tmp_path):
    want = write_run(store, rows)["frames"]
    assert store.export("frames", "json", tmp_path / "frames.json") == 7
    got = json.loads((tmp_path / "frames.json").read_text())
    assert isinstance(got, list)
    assert [row["x_min"] is None for row in got] == [v is None for v in want.column("x_min").to_pylist()]
    assert [row["stamp_ns"] for row in got] == want.column("stamp_ns").to_pylist()
    assert got[0]["run_id"] == "run-a"
    assert np.allclose([r["x_max"] for r in got if r["x_max"] is not None],
                       [v for v in want.column("x_max").to_pylist() if v is not None])


def test_exporting_an_empty_table_writes_an_empty_file_of_its_format(store, tmp_path):
    assert store.export("tf", "json", tmp_path / "tf.json") == 0
    assert json.loads((tmp_path / "tf.json").read_text()) == []
    assert store.export("tf", "parquet", tmp_path / "tf.parquet") == 0
    assert pq.read_table(tmp_path / "tf.parquet").schema.equals(TABLES["tf"].schema)


def test_exporting_into_a_missing_directory_is_a_store_error(store, tmp_path):
    with pytest.raises(StoreError, match="does not exist"):
        store.export("tf", "csv", tmp_path / "missing" / "tf.csv")


# -- deletion and the input cache ----------------------------------------------------------------


def test_deleting_a_run_removes_it_and_its_features(store, rows):
    write_run(store, rows, "run-a")
    write_run(store, rows, "run-b")
    given, _ = rows("obstacles", 3, run_id="run-a")
    with store.begin_run("run-a", scope_key="cfg1") as writer:
        writer.append("obstacles", given)
        writer.commit()

    store.delete_run("run-a")
    assert store.run_ids() == ["run-b"]
    assert not store.has_run("run-a", "cfg1")
    assert store.query("SELECT DISTINCT run_id FROM wrench").to_pylist() == [{"run_id": "run-b"}]
    assert store.query("SELECT count(*) AS n FROM obstacles").to_pylist() == [{"n": 0}]
    assert list((store.root / "staging").iterdir()) == []
    with pytest.raises(StoreError, match="no run 'run-a'"):
        store.delete_run("run-a")


def test_the_input_cache_remembers_run_ids_while_the_run_exists(store, rows, tmp_path):
    bag = tmp_path / "a.bag"
    bag.write_bytes(b"x" * 10)
    key = InputKey.of(bag)
    assert key.size_bytes == 10
    assert store.lookup_input(key) is None
    write_run(store, rows, "run-a")
    store.remember_input(key, "run-a")
    assert Store.open(store.root).lookup_input(key) == "run-a"

    bag.write_bytes(b"y" * 11)
    assert store.lookup_input(InputKey.of(bag)) is None
    store.delete_run("run-a")
    assert store.lookup_input(key) is None


def test_the_input_key_of_a_directory_covers_the_files_inside(tmp_path):
    bag = tmp_path / "bag2"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("x")
    (bag / "bag2_0.db3").write_bytes(b"12345")
    key = InputKey.of(bag)
    assert key.size_bytes == 6
    (bag / "bag2_0.db3").write_bytes(b"123456")
    assert InputKey.of(bag) != key


def test_the_input_cache_is_safe_with_concurrent_writers(store):
    def remember(worker: int) -> None:
        own = Store.open(store.root)
        for i in range(25):
            own.remember_input(InputKey(f"/bags/{worker}-{i}.bag", i, i), f"run-{worker}-{i}")

    threads = [threading.Thread(target=remember, args=(w,)) for w in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    with sqlite3.connect(store.root / "inputs.sqlite") as con:
        assert con.execute("SELECT count(*) FROM inputs").fetchone() == (100,)


def test_a_new_input_cache_gets_its_table_in_the_commit_of_its_first_entry(tmp_path, monkeypatch):
    from workbench.store.inputs import InputCache

    statements: list[str] = []
    connect = InputCache._connect

    def traced(self: InputCache) -> sqlite3.Connection:
        con = connect(self)
        con.set_trace_callback(statements.append)
        return con

    monkeypatch.setattr(InputCache, "_connect", traced)
    cache = InputCache(tmp_path / "inputs.sqlite")
    cache.remember(InputKey("/bags/a.bag", 1, 2), "run-a")
    assert [s.split()[0] for s in statements] == ["BEGIN", "CREATE", "INSERT", "COMMIT"]  # one commit
    assert cache.lookup(InputKey("/bags/a.bag", 1, 2)) == "run-a"


def test_a_table_in_an_old_version_names_the_command_that_writes_it_again(store, rows):
    from workbench.store import layout
    from workbench.store.store import redo_advice

    write_run(store, rows)
    path = layout.manifest_path(layout.unit_dir(store.root, "run-a", None))
    manifest = json.loads(path.read_text())
    manifest["tables"]["wrench"]["table_version"] = 0
    path.write_text(json.dumps(manifest))
    with pytest.raises(StoreError, match=r"reads version 1; re-ingest it with --force"):
        store.table("wrench")
    # Tables a later stage writes are made again by that stage, not by a re-ingest.
    assert redo_advice(TABLES["replays"], "run-a") == "replay it again (workbench replay run-a)"
    assert redo_advice(TABLES["obstacles"], "run-a") == (
        "recompute its features (workbench features --force --runs run-a)")
    assert "push-events --force" in redo_advice(TABLES["push_events"], "run-a")
