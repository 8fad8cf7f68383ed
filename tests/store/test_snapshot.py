"""``Store.snapshot``: the queries of a block share one connection and stay read-only."""

from __future__ import annotations

import pytest

from workbench.store import Store
from workbench.store.views import QueryRefusedError


def write_run(store: Store, rows, run_id: str, seed: int = 0) -> None:  # type: ignore[no-untyped-def]
    with store.begin_run(run_id) as writer:
        for name in ("runs", "wrench", "frames"):
            given, _ = rows(name, 7, run_id=run_id, seed=seed)
            writer.append(name, given)
        writer.commit()


def _count_connections(store: Store, monkeypatch: pytest.MonkeyPatch) -> list[int]:
    made = [0]
    connect = store.connect

    def counting(**kw: bool):  # type: ignore[no-untyped-def]
        made[0] += 1
        return connect(**kw)

    monkeypatch.setattr(store, "connect", counting)
    return made


def test_queries_in_a_snapshot_share_one_connection_and_give_the_same_rows(store, rows, monkeypatch):
    write_run(store, rows, "run-a")
    write_run(store, rows, "run-b", seed=1)
    sql = "SELECT run_id, count(*) AS n FROM wrench GROUP BY run_id ORDER BY run_id"
    alone = [store.query(sql), store.query("SELECT count(*) AS n FROM frames")]
    made = _count_connections(store, monkeypatch)
    with store.snapshot():
        shared = [store.query(sql), store.query("SELECT count(*) AS n FROM frames")]
        with store.snapshot():  # nested: the outer block's connection
            store.query(sql)
    assert made[0] == 1
    assert [t.to_pylist() for t in shared] == [t.to_pylist() for t in alone]
    store.query(sql)
    assert made[0] == 2  # after the block, a query makes its own connection again


def test_a_snapshot_stays_read_only(store, rows, tmp_path):
    write_run(store, rows, "run-a")
    with store.snapshot():
        with pytest.raises(QueryRefusedError):
            store.query(f"COPY frames TO '{tmp_path / 'x.csv'}'")
        assert store.query("SELECT count(DISTINCT run_id) AS n FROM frames").to_pylist() == [{"n": 1}]
    assert not (tmp_path / "x.csv").exists()
