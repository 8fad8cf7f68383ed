"""Store.query is read-only by default: it cannot write, attach, install or read outside the store."""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from workbench.core.errors import StoreError
from workbench.store import Store
from workbench.store.views import QueryRefusedError

Rows = Callable[..., tuple[dict[str, object], pa.Table]]


def snapshot(root: Path) -> dict[str, str]:
    """Every file of the store with the hash of its bytes."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture
def filled(store: Store, rows: Rows) -> Store:
    with store.begin_run("run-a") as writer:
        given, _ = rows("wrench", 50, run_id="run-a")
        writer.append("wrench", given)
        writer.commit()
    with store.begin_run("run-a", scope_key="cfg1") as writer:
        given, _ = rows("obstacles", 5, run_id="run-a", config_hash="cfg1")
        writer.append("obstacles", given)
        writer.commit()
    return store


def wrench_file(store: Store) -> Path:
    return store.root / "runs" / "run-a" / "wrench.parquet"


def attacks(store: Store, outside: Path) -> list[str]:
    inside = wrench_file(store)
    return [
        f"COPY (SELECT * FROM wrench WHERE false) TO '{inside}' (FORMAT parquet)",
        f"COPY (SELECT * FROM wrench) TO '{inside.with_name('extra.parquet')}' (FORMAT parquet)",
        f"COPY (SELECT 1 AS a) TO '{outside / 'out.csv'}'",
        f"COPY wrench FROM '{outside / 'in.csv'}'",
        f"EXPORT DATABASE '{outside / 'dump'}'",
        f"ATTACH '{outside / 'other.duckdb'}' AS other",
        "INSTALL httpfs",
        "LOAD httpfs",
        "SET enable_external_access = true",
        "SET lock_configuration = false",
        "RESET allowed_directories",
        f"SET allowed_directories = ['{outside}/']",
        "PRAGMA enable_profiling",
        f"PRAGMA profiling_output = '{outside / 'profile.txt'}'",
        "CREATE TABLE copy AS SELECT * FROM wrench",
        "CREATE OR REPLACE VIEW wrench AS SELECT 1 AS a",
        "INSERT INTO wrench SELECT * FROM wrench",
        "DELETE FROM wrench",
        "UPDATE wrench SET fx = 0",
        "DROP VIEW wrench",
        f"SELECT 1; COPY (SELECT 1 AS a) TO '{outside / 'second.csv'}'",
        f"EXPLAIN ANALYZE COPY (SELECT 1 AS a) TO '{outside / 'explained.csv'}'",
        f"/* hidden */ EXPLAIN (ANALYZE) COPY (SELECT 1 AS a) TO '{outside / 'explained2.csv'}'",
        "SELECT * FROM read_csv('/etc/passwd')",
        f"SELECT * FROM read_csv('{store.root / 'runs'}/../../../../../../etc/passwd')",
        f"SELECT * FROM read_parquet('{outside / 'elsewhere.parquet'}')",
        f"SELECT * FROM read_text('{store.root / 'store.json'}')",
        "SELECT * FROM glob('/etc/*')",
    ]


def test_every_attack_is_refused_with_one_line_and_the_store_is_byte_identical(
        filled: Store, tmp_path: Path) -> None:
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "in.csv").write_text("run_id\nx\n")
    pq.write_table(pa.table({"a": [1, 2]}), outside / "elsewhere.parquet")
    before = snapshot(filled.root)
    outside_before = sorted(p.name for p in outside.iterdir())
    for sql in attacks(filled, outside):
        with pytest.raises(QueryRefusedError) as info:
            filled.query(sql)
        message = str(info.value)
        assert "\n" not in message, sql
        assert "--allow-write" in message, sql
        assert info.value.exit_code == 2
    assert snapshot(filled.root) == before
    assert sorted(p.name for p in outside.iterdir()) == outside_before
    assert filled.query("SELECT count(*) AS n FROM wrench").column("n").to_pylist() == [50]


def test_reading_queries_still_work(filled: Store) -> None:
    assert filled.query("SELECT count(*) AS n FROM wrench").column("n").to_pylist() == [50]
    assert filled.query("WITH w AS (SELECT * FROM wrench) SELECT count(*) AS n FROM w").num_rows == 1
    assert filled.query("FROM obstacles SELECT count(*) AS n").column("n").to_pylist() == [5]
    assert "run_id" in filled.query("DESCRIBE wrench").column("column_name").to_pylist()
    assert "wrench" in filled.query("SHOW TABLES").column("name").to_pylist()
    assert filled.query("SUMMARIZE wrench").num_rows > 0
    assert filled.query("PRAGMA table_info('wrench')").num_rows > 0
    assert filled.query("EXPLAIN SELECT * FROM wrench").num_rows > 0
    assert filled.query("EXPLAIN ANALYZE SELECT * FROM wrench").num_rows > 0
    assert filled.query("SELECT count(*) AS n FROM labels").num_rows == 1
    # the store's own Parquet files can be read directly
    n = filled.query(f"SELECT count(*) AS n FROM read_parquet('{wrench_file(filled)}')")
    assert n.column("n").to_pylist() == [50]


def test_bad_sql_is_still_a_query_failure_not_a_refusal(filled: Store) -> None:
    with pytest.raises(StoreError, match="query failed") as info:
        filled.query("SELEC 1")
    assert not isinstance(info.value, QueryRefusedError)


def test_a_connection_is_locked_but_can_register_arrow_tables(filled: Store, tmp_path: Path) -> None:
    con = filled.connect()
    try:
        con.register("sel", pa.table({"run_id": ["run-a"]}))
        got = con.execute("SELECT count(*) FROM wrench WHERE run_id IN (SELECT run_id FROM sel)").fetchall()
        assert got == [(50,)]
        with pytest.raises(Exception, match="locked"):
            con.execute("SET enable_external_access = true")
        with pytest.raises(Exception, match="disabled by configuration"):
            con.execute(f"COPY (SELECT 1 AS a) TO '{tmp_path / 'x.csv'}'")
    finally:
        con.close()
    assert not (tmp_path / "x.csv").exists()


def test_allow_write_gives_duckdb_its_full_power(filled: Store, tmp_path: Path) -> None:
    out = tmp_path / "out.csv"
    filled.query(f"COPY (SELECT count(*) AS n FROM wrench) TO '{out}'", allow_write=True)
    assert out.read_text().split() == ["n", "50"]
    got = filled.query("SELECT content FROM read_text('/etc/passwd')", allow_write=True)
    assert "root" in got.column("content").to_pylist()[0]
