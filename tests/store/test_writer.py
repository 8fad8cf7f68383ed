"""RunWriter: validation of appended rows, streaming, and atomic commits under crashes and concurrency."""

from __future__ import annotations

import json
import signal
import threading

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from workbench.core.errors import StoreError
from workbench.store import TABLES, Store
from workbench.store import writer as writer_module
from workbench.store.writer import ROW_GROUP_ROWS


def wrench(n: int, **overrides: object) -> dict[str, object]:
    cols: dict[str, object] = {
        "stamp_ns": np.arange(n, dtype=np.int64), "log_time_ns": np.arange(n, dtype=np.int64),
        "topic": "/ft", "frame_id": "ft_link",
        **{k: np.zeros(n) for k in ("fx", "fy", "fz", "tx", "ty", "tz")},
    }
    cols.update(overrides)
    return cols


def staging_entries(store: Store) -> list[str]:
    return sorted(p.name for p in (store.root / "staging").iterdir())


# -- validation ----------------------------------------------------------------------------------


@pytest.mark.parametrize(("columns", "message"), [
    (wrench(3, force_x=np.zeros(3)), "table 'wrench': unknown column 'force_x'"),
    ({k: v for k, v in wrench(3).items() if k != "fz"}, "table 'wrench': missing column 'fz'"),
    (wrench(3, fy=np.zeros(4)), "table 'wrench': column 'fy' has 4 values, but column 'stamp_ns' has 3"),
    (wrench(3, fx=np.zeros((3, 2))), "table 'wrench': column 'fx': expected a 1-D array"),
    (wrench(3, stamp_ns=[1, None, 3]), "table 'wrench': column 'stamp_ns': 1 of 3 values are null"),
    (wrench(3, stamp_ns=np.array([0.5, 1.0, 2.0])), "table 'wrench': column 'stamp_ns': values do not fit"),
    (wrench(3, run_id="run-b"), "column 'run_id' holds 'run-b', but this writer writes run_id 'run-a'"),
])
def test_a_bad_batch_is_refused_with_the_table_and_column_named(store, columns, message):
    with store.begin_run("run-a") as writer:
        with pytest.raises(StoreError, match=message):
            writer.append("wrench", columns)
        writer.append("wrench", wrench(2))  # the writer is still usable after a refused batch
        writer.commit()
    assert store.table("wrench").num_rows == 2


def test_an_int64_value_too_large_for_an_int32_column_is_refused(store, rows):
    given, _ = rows("frames", 2)
    given["frame_index"] = np.array([0, 2**40])
    with store.begin_run("run-a") as writer, pytest.raises(StoreError, match="column 'frame_index'"):
        writer.append("frames", given)


def test_numpy_dtypes_are_cast_to_the_schema_types_and_nan_is_null_where_nulls_are_allowed(store, rows):
    given, _ = rows("frames", 3)
    given.update(frame_index=np.array([0, 1, 2], dtype=np.int64), width=np.array([4, 4, 4], dtype=np.uint16),
                 x_min=np.array([0.1, np.nan, 0.3], dtype=np.float64))
    with store.begin_run("run-a") as writer:
        writer.append("frames", given)
        writer.commit()
    got = store.table("frames")
    assert got.schema.field("frame_index").type == pa.int32()
    assert got.schema.field("x_min").type == pa.float32()
    x_min = got.column("x_min").to_pylist()
    assert x_min[1] is None
    assert x_min[0] == pytest.approx(0.1)
    assert x_min[2] == pytest.approx(0.3)
    assert got.column("width").to_pylist() == [4, 4, 4]


def test_the_masked_values_of_a_masked_array_are_stored_as_nulls(store, rows):
    given, _ = rows("frames", 3)
    given["x_min"] = np.ma.array([0.5, 2.0, 0.25], mask=[False, True, False])
    with store.begin_run("run-a") as writer:
        writer.append("frames", given)
        writer.commit()
    assert store.table("frames").column("x_min").to_pylist() == [0.5, None, 0.25]


def test_nan_stays_nan_where_nulls_are_not_allowed(store):
    with store.begin_run("run-a") as writer:
        writer.append("wrench", wrench(2, fx=np.array([np.nan, 1.0])))
        writer.commit()
    fx = store.table("wrench").column("fx")
    assert fx.null_count == 0
    assert np.isnan(fx.to_numpy()[0])


def test_run_id_may_be_left_out_and_scalars_are_repeated(store):
    with store.begin_run("run-a") as writer:
        writer.append("wrench", wrench(4))
        writer.commit()
    got = store.table("wrench")
    assert got.column("run_id").to_pylist() == ["run-a"] * 4
    assert got.column("topic").to_pylist() == ["/ft"] * 4


def test_arrow_tables_and_record_batches_are_accepted(store):
    table = pa.table(wrench(3, topic=["/a", "/b", "/c"], frame_id=["f"] * 3))
    with store.begin_run("run-a") as writer:
        writer.append("wrench", table)
        writer.append("wrench", table.to_batches()[0])
        writer.commit()
    assert store.table("wrench").column("topic").to_pylist() == ["/a", "/b", "/c"] * 2


def test_a_table_of_the_other_scope_is_refused_with_a_hint(store, rows):
    given, _ = rows("obstacles", 2)
    with store.begin_run("run-a") as writer, pytest.raises(StoreError, match="scope_key=<config hash>"):
        writer.append("obstacles", given)
    with store.begin_run("run-a", scope_key="cfg1") as writer, pytest.raises(StoreError, match="scope 'run'"):
        writer.append("wrench", wrench(1))


def test_provenance_must_be_json(store):
    with store.begin_run("run-a") as writer, pytest.raises(StoreError, match="provenance 'when'"):
        writer.set_provenance(when=object())


@pytest.mark.parametrize("bad", ["", "../up", "a/b", ".hidden", "x.old"])
def test_a_run_id_that_cannot_name_a_directory_is_refused(store, bad):
    with pytest.raises(StoreError, match="cannot name a store directory"):
        store.begin_run(bad)


# -- lifecycle -----------------------------------------------------------------------------------


def test_an_exception_in_the_with_block_aborts_and_leaves_nothing(store):
    def ingest() -> None:
        with store.begin_run("run-a") as writer:
            writer.append("wrench", wrench(5))
            raise RuntimeError("decoder exploded")

    with pytest.raises(RuntimeError, match="decoder exploded"):
        ingest()
    assert store.run_ids() == []
    assert staging_entries(store) == []
    with store.begin_run("run-a") as again:  # the lock was released
        assert not again.already_committed


def test_leaving_the_block_without_commit_aborts(store):
    with store.begin_run("run-a") as writer:
        writer.append("wrench", wrench(5))
    assert not store.has_run("run-a")
    with pytest.raises(StoreError, match="closed"):
        writer.append("wrench", wrench(1))


def test_a_committed_run_is_reported_as_already_committed_and_refuses_appends(store):
    with store.begin_run("run-a") as writer:
        writer.append("wrench", wrench(5))
        writer.commit()
    with store.begin_run("run-a") as writer:
        assert writer.already_committed
        assert not writer.replaces
        with pytest.raises(StoreError, match=r"already committed.*force=True"):
            writer.append("wrench", wrench(1))
    assert store.table("wrench").num_rows == 5


def test_force_replaces_a_committed_run(store):
    with store.begin_run("run-a") as writer:
        writer.append("wrench", wrench(5))
        writer.commit()
    with store.begin_run("run-a", force=True) as writer:
        assert not writer.already_committed
        assert writer.replaces
        writer.append("wrench", wrench(2))
        writer.commit()
    assert store.table("wrench").num_rows == 2
    assert staging_entries(store) == []


def test_force_replace_works_where_directories_cannot_be_exchanged(store, monkeypatch):
    monkeypatch.setattr(writer_module, "exchange_dirs", lambda a, b: False)
    test_force_replaces_a_committed_run(store)


def test_a_replace_that_died_between_its_renames_gets_the_old_run_back(store):
    with store.begin_run("run-a") as writer:
        writer.append("wrench", wrench(5))
        writer.commit()
    (store.root / "runs" / "run-a").rename(store.root / "staging" / "run-a.old")
    (store.root / "staging" / "run-a").mkdir()  # the new, unpublished copy
    assert not store.has_run("run-a")

    reopened = Store.open(store.root)
    assert reopened.table("wrench").num_rows == 5
    assert staging_entries(reopened) == []


def test_big_appends_are_streamed_to_disk_in_row_groups_before_commit(store):
    batch = ROW_GROUP_ROWS // 4 + 1
    with store.begin_run("run-a") as writer:
        for _ in range(9):
            writer.append("wrench", wrench(batch))
        staged = store.root / "staging" / "run-a" / "wrench.parquet"
        # The second row group is queued only once the first is written (by the helper thread).
        assert staged.stat().st_size > 100_000
        writer.commit()
    meta = pq.ParquetFile(store.root / "runs" / "run-a" / "wrench.parquet").metadata
    assert meta.num_rows == 9 * batch
    assert meta.num_row_groups >= 2
    assert max(meta.row_group(i).num_rows for i in range(meta.num_row_groups)) <= ROW_GROUP_ROWS


def test_a_row_group_that_cannot_be_written_fails_the_run_with_a_store_error(store, monkeypatch):
    def disk_full(self: object, *args: object, **kwargs: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pq.ParquetWriter, "write_table", disk_full)
    with store.begin_run("run-a") as writer:
        writer.append("wrench", wrench(ROW_GROUP_ROWS))  # written by the helper thread, which fails
        with pytest.raises(StoreError, match=r"No space left on device\); is the disk full"):
            writer.append("wrench", wrench(ROW_GROUP_ROWS))  # waits for that write first
    assert not store.has_run("run-a")
    assert staging_entries(store) == []


def test_threads_writing_the_same_run_commit_it_once(store):
    outcomes: list[str] = []

    def ingest() -> None:
        with store.begin_run("run-a") as writer:
            if writer.already_committed:
                outcomes.append("skipped")
                return
            writer.append("wrench", wrench(10))
            writer.commit()
            outcomes.append("committed")

    threads = [threading.Thread(target=ingest) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(outcomes) == ["committed", "skipped", "skipped"]
    assert store.table("wrench").num_rows == 10


# -- separate processes --------------------------------------------------------------------------


@pytest.mark.timeout(120)
def test_a_writer_killed_mid_append_leaves_no_run_and_its_staging_is_swept(tmp_path, worker):
    root = tmp_path / "store"
    victim = worker(str(root), "run-a", "--batches", "6", "--rows", "200000", "--pause-after", "3")
    victim.wait_for("paused")
    store = Store.open(root, readonly=True)
    assert staging_entries(store) == ["run-a"]
    victim.proc.send_signal(signal.SIGKILL)
    victim.proc.wait()

    assert store.run_ids() == []
    assert not store.has_run("run-a")
    assert store.query("SELECT count(*) AS n FROM wrench").to_pylist() == [{"n": 0}]
    writable = Store.open(root)
    assert staging_entries(writable) == []

    assert worker(str(root), "run-a", "--batches", "6", "--rows", "200000").finish()[-1] == "committed"
    clean_root = tmp_path / "clean"
    assert worker(str(clean_root), "run-a", "--batches", "6", "--rows", "200000").finish()[-1] == "committed"
    assert writable.table("wrench").equals(Store.open(clean_root).table("wrench"))


@pytest.mark.timeout(120)
def test_opening_the_store_for_writing_leaves_a_live_writer_alone(tmp_path, worker):
    root = tmp_path / "store"
    live = worker(str(root), "run-a", "--batches", "2", "--pause-after", "1")
    live.wait_for("paused")
    store = Store.open(root)
    assert store.sweep() == []
    assert staging_entries(store) == ["run-a"]
    live.resume()
    assert live.finish()[-1] == "committed"
    assert store.table("wrench").num_rows == 200


@pytest.mark.timeout(120)
def test_two_processes_write_different_runs_into_one_store_at_once(tmp_path, worker):
    root = tmp_path / "store"
    Store.open(root, create=True)
    a = worker(str(root), "run-a", "--batches", "4", "--rows", "5000", "--value", "1")
    b = worker(str(root), "run-b", "--batches", "4", "--rows", "5000", "--value", "2")
    assert a.finish()[-1] == "committed"
    assert b.finish()[-1] == "committed"
    store = Store.open(root)
    assert store.run_ids() == ["run-a", "run-b"]
    fx = store.query("SELECT run_id, min(fx) AS lo, max(fx) AS hi, count(*) AS n FROM wrench "
                     "GROUP BY run_id ORDER BY run_id").to_pylist()
    assert fx == [{"run_id": "run-a", "lo": 1.0, "hi": 1.0, "n": 20000},
                  {"run_id": "run-b", "lo": 2.0, "hi": 2.0, "n": 20000}]


@pytest.mark.timeout(120)
def test_two_processes_writing_the_same_run_commit_it_once(tmp_path, worker):
    root = tmp_path / "store"
    Store.open(root, create=True)
    first = worker(str(root), "run-a", "--batches", "2", "--pause-after", "1", "--value", "1")
    first.wait_for("paused")  # holds the lock
    second = worker(str(root), "run-a", "--batches", "2", "--value", "2")  # waits for the lock
    first.resume()
    assert first.finish()[-1] == "committed"
    assert second.finish() == ["skipped"]
    store = Store.open(root)
    assert store.manifest("run-a")["provenance"] == {"value": 1.0}


@pytest.mark.timeout(120)
def test_readers_see_the_old_or_the_new_run_while_it_is_force_replaced(tmp_path, worker):
    root = tmp_path / "store"
    rows_per_run = 3 * 500
    assert worker(str(root), "run-a", "--batches", "3", "--rows", "500").finish() == ["begun", *[
        f"appended {i}" for i in range(3)], "committed"]
    store = Store.open(root, readonly=True)
    replacer = worker(str(root), "run-a", "--batches", "3", "--rows", "500", "--force", "--repeat", "15",
                      "--value", "10")
    seen = set()
    while replacer.proc.poll() is None:
        assert store.has_run("run-a")
        got = store.table("wrench", ["run-a"])
        assert got.num_rows == rows_per_run
        values = set(got.column("fx").to_pylist())
        assert len(values) == 1
        seen |= values
        [summary] = store.query("SELECT count(*) AS n, min(fx) = max(fx) AS same FROM wrench").to_pylist()
        assert summary == {"n": rows_per_run, "same": True}
        manifest = json.loads((root / "runs" / "run-a" / "manifest.json").read_text())
        assert manifest["tables"]["wrench"]["rows"] == rows_per_run
    assert replacer.finish().count("committed") == 15
    assert store.table("wrench").column("fx").to_pylist() == [24.0] * rows_per_run
    assert seen <= {1.0, *map(float, range(10, 25))}
    assert staging_entries(store) == []


def test_a_features_unit_holds_only_the_tables_its_producer_wrote(store):
    with store.begin_run("run-a", scope_key="cfg1") as writer:
        writer.commit()
    unit = store.root / "features" / "cfg1" / "run-a"
    assert sorted(p.name for p in unit.iterdir()) == ["manifest.json"]
    assert store.has_run("run-a", "cfg1")
    with store.begin_run("run-b", scope_key="cfg1") as writer:
        writer.append("obstacles", {name: [] for name in TABLES["obstacles"].column_names})
        writer.commit()
    unit = store.root / "features" / "cfg1" / "run-b"
    assert sorted(p.name for p in unit.iterdir()) == ["manifest.json", "obstacles.parquet"]
    assert pq.read_schema(unit / "obstacles.parquet").equals(TABLES["obstacles"].schema)


def test_opening_for_writing_leaves_unknown_staging_entries_alone(store):
    stray = store.root / "staging" / "not a run"
    stray.mkdir()
    assert Store.open(store.root).sweep() == []
    assert stray.is_dir()
