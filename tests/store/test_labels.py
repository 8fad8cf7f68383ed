"""The label event log: append-only events, current labels, undo, stale versions, the labels view."""

from __future__ import annotations

import sqlite3
import threading
from pathlib import Path

import pytest

from workbench.core import StoreError
from workbench.store import LabelChange, LabelLog, Store, label_view_schema

RUN_A, RUN_B = "run-a", "run-b"


@pytest.fixture
def log(tmp_path: Path) -> LabelLog:
    return LabelLog(tmp_path / "labels.sqlite")


def test_a_store_without_labels_reads_as_empty(log: LabelLog) -> None:
    assert log.version() == 0
    assert log.history() == []
    assert log.current() == {}
    assert log.label(RUN_A).is_empty
    assert log.table().schema == label_view_schema()
    assert not log.path.exists()  # reading never creates the file


def test_the_current_label_is_the_latest_event_per_field_and_each_event_keeps_the_previous_value(
        log: LabelLog) -> None:
    log.write([LabelChange(RUN_A, "terrain", "flat"), LabelChange(RUN_A, "rock", "r1")], author="ana",
              source="test")
    log.write([LabelChange(RUN_A, "terrain", "uphill")], author="ben", source="test")
    label = log.label(RUN_A)
    assert (label.terrain, label.rock, label.author) == ("uphill", "r1", "ben")
    terrain = [(e.previous, e.value, e.author) for e in log.history(RUN_A) if e.field == "terrain"]
    assert terrain == [(None, "flat", "ana"), ("flat", "uphill", "ben")]
    assert label.version == log.version(RUN_A) == 3


def test_events_cannot_be_updated_or_deleted_even_with_plain_sql(log: LabelLog) -> None:
    log.write([LabelChange(RUN_A, "note", "first")], author="ana", source="test")
    con = sqlite3.connect(log.path)
    for sql in ("UPDATE events SET value = '\"x\"'", "DELETE FROM events", "DELETE FROM batches"):
        with pytest.raises(sqlite3.DatabaseError, match="append-only"):
            con.execute(sql)
    con.close()
    assert log.label(RUN_A).note == "first"


def test_writing_the_value_a_field_already_has_records_nothing(log: LabelLog) -> None:
    log.write([LabelChange(RUN_A, "outcome", "moved")], author="ana", source="test")
    again = log.write([LabelChange(RUN_A, "outcome", "moved")], author="ana", source="test")
    assert again.events == ()
    assert again.batch_id is None
    assert len(log.history()) == 1


def test_a_batch_with_one_malformed_change_writes_nothing(log: LabelLog) -> None:
    log.write([LabelChange(RUN_B, "note", "keep")], author="ana", source="test")
    bad = [LabelChange(RUN_A, "terrain", "flat"), LabelChange(RUN_A, "window", (5, 1))]
    with pytest.raises(StoreError, match="start before it ends"):
        log.write(bad, author="ana", source="test")
    with pytest.raises(StoreError, match="unknown label field"):
        log.write([LabelChange(RUN_A, "colour", "red")], author="ana", source="test")  # type: ignore[arg-type]
    assert [e.run_id for e in log.history()] == [RUN_B]


def test_undo_restores_the_previous_values_of_the_last_change_and_repeating_it_walks_back(
        log: LabelLog) -> None:
    log.write([LabelChange(RUN_A, "terrain", "flat")], author="ana", source="test")
    log.write([LabelChange(RUN_A, "terrain", "uphill"), LabelChange(RUN_A, "valid", False)], author="ana",
              source="test")
    first = log.undo(RUN_A, author="ben")
    assert {(e.field, e.previous, e.value) for e in first.events} == {("terrain", "uphill", "flat"),
                                                                      ("valid", False, None)}
    assert log.label(RUN_A).terrain == "flat"
    log.undo(RUN_A, author="ben")
    assert log.label(RUN_A).is_empty
    assert log.undo(RUN_A, author="ben").events == ()
    assert len(log.history(RUN_A)) == 6  # nothing was overwritten: 3 changes, 3 undos
    assert log.table().num_rows == 0  # a run whose every change is undone is not labelled


def test_an_undo_only_touches_its_own_run(log: LabelLog) -> None:
    log.write([LabelChange(RUN_A, "rock", "r1"), LabelChange(RUN_B, "rock", "r2")], author="ana",
              source="csv")
    log.undo(RUN_A, author="ana")
    assert log.label(RUN_A).rock is None
    assert log.label(RUN_B).rock == "r2"


def test_a_write_with_a_stale_version_still_wins_and_reports_what_the_writer_missed(log: LabelLog) -> None:
    seen = log.write([LabelChange(RUN_A, "terrain", "flat")], author="tab1", source="web").versions[RUN_A]
    log.write([LabelChange(RUN_A, "outcome", "moved")], author="cli", source="cli set")
    res = log.write([LabelChange(RUN_A, "terrain", "downhill")], author="tab1", source="web",
                    expected={RUN_A: seen})
    assert [(e.author, e.field) for e in res.stale] == [("cli", "outcome")]
    label = log.label(RUN_A)
    assert (label.terrain, label.outcome) == ("downhill", "moved")  # no edit lost
    fresh = log.write([LabelChange(RUN_A, "note", "ok")], author="tab1", source="web",
                      expected={RUN_A: res.versions[RUN_A]})
    assert fresh.stale == ()


def test_a_retried_request_with_the_same_client_key_is_not_applied_twice(log: LabelLog) -> None:
    first = log.write([LabelChange(RUN_A, "note", "once")], author="web", source="web", client_key="k1")
    log.write([LabelChange(RUN_A, "note", "later")], author="cli", source="cli")
    retry = log.write([LabelChange(RUN_A, "note", "once")], author="web", source="web", client_key="k1")
    assert retry.replayed
    assert retry.events == first.events
    assert log.label(RUN_A).note == "later"
    assert len(log.history()) == 2


def test_values_keep_their_types_and_exact_nanoseconds(log: LabelLog) -> None:
    window = (1_700_000_000_123_456_789, 1_700_000_002_987_654_321)
    log.write([LabelChange(RUN_A, "window", window), LabelChange(RUN_A, "valid", False),
               LabelChange(RUN_A, "note", 'quotes " and ünïcode')], author="ana", source="test")
    label = LabelLog(log.path, readonly=True).label(RUN_A)
    assert (label.window, label.valid, label.note) == (window, False, 'quotes " and ünïcode')


def test_concurrent_writers_lose_no_event_and_chain_previous_values(log: LabelLog) -> None:
    def writer(k: int) -> None:
        for i in range(40):
            log.write([LabelChange(RUN_A, "note", f"t{k}-{i}")], author=f"t{k}", source="test")

    threads = [threading.Thread(target=writer, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    events = log.history(RUN_A)
    assert sorted(e.value for e in events) == sorted(f"t{k}-{i}" for k in range(4) for i in range(40))  # type: ignore[type-var]
    assert [e.previous for e in events[1:]] == [e.value for e in events[:-1]]


def test_threads_creating_a_fresh_label_database_at_once_all_get_their_writes_in(tmp_path: Path) -> None:
    # The first writers of a new file race to switch it to WAL mode, a lock SQLite's busy handler
    # does not wait for; this used to lose a whole writer's events now and then (one CI run).
    lost: list[str] = []
    for trial in range(60):
        log = LabelLog(tmp_path / f"fresh{trial}.sqlite")

        def writer(k: int, log: LabelLog = log) -> None:
            try:
                log.write([LabelChange(RUN_A, "note", f"t{k}")], author=f"t{k}", source="test")
            except StoreError as err:
                lost.append(str(err))

        threads = [threading.Thread(target=writer, args=(k,)) for k in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert len(log.history(RUN_A)) == 4 - len(lost)
    assert lost == []


def test_a_label_database_of_another_version_is_refused_with_a_hint(log: LabelLog) -> None:
    log.write([LabelChange(RUN_A, "note", "x")], author="ana", source="test")
    con = sqlite3.connect(log.path)
    con.execute("UPDATE meta SET value = '99' WHERE key = 'schema_version'")
    con.commit()
    con.close()
    with pytest.raises(StoreError, match=r"schema version 99.*export its labels"):
        log.label(RUN_A)


def test_the_labels_view_has_one_row_per_labelled_run_and_valid_defaults_to_true(tmp_path: Path) -> None:
    store = Store.open(tmp_path / "store", create=True)
    empty = store.query("SELECT * FROM labels")
    assert empty.num_rows == 0
    assert empty.column_names == [f.name for f in label_view_schema()]
    store.labels.write([LabelChange(RUN_A, "terrain", "flat"), LabelChange(RUN_B, "valid", False)],
                       author="ana", source="test")
    rows = Store.open(tmp_path / "store", readonly=True).query(
        "SELECT run_id, terrain, valid FROM labels ORDER BY run_id").to_pylist()
    assert rows == [{"run_id": RUN_A, "terrain": "flat", "valid": True},
                    {"run_id": RUN_B, "terrain": None, "valid": False}]


def test_a_read_only_store_cannot_write_labels(tmp_path: Path) -> None:
    Store.open(tmp_path / "store", create=True)
    with pytest.raises(StoreError, match="read-only"):
        Store.open(tmp_path / "store", readonly=True).labels.write(
            [LabelChange(RUN_A, "note", "x")], author="ana", source="test")


def test_a_read_only_folder_is_read_as_is_when_sqlite_cannot_make_its_wal_index(
        log: LabelLog, monkeypatch: pytest.MonkeyPatch) -> None:
    log.write([LabelChange(RUN_A, "note", "kept")], author="ana", source="test")
    real = LabelLog._connect

    class Refusing:  # what sqlite3 does when it cannot create labels.sqlite-shm next to the file
        def __init__(self, con: sqlite3.Connection) -> None:
            self.con = con

        def execute(self, *args: object) -> None:
            raise sqlite3.OperationalError("unable to open database file")

        def close(self) -> None:
            self.con.close()

    def connect(self: LabelLog, *, immutable: bool = False) -> object:
        con = real(self, immutable=immutable)
        return con if immutable else Refusing(con)

    monkeypatch.setattr(LabelLog, "_connect", connect)
    assert LabelLog(log.path, readonly=True).label(RUN_A).note == "kept"
