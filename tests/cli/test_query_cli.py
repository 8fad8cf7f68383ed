"""`workbench query` is read-only by default (issue 13, item 5): attacks are refused in one line with
exit 2 and leave every file of the store byte-identical; `--allow-write` lifts the lockdown."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pytest
from factories import make_clouds, make_wrenches, write_bag


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "workbench", *args], capture_output=True, text=True,
                          check=False, timeout=300)


def snapshot(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.mktemp("query")
    bags = base / "bags"
    bags.mkdir()
    write_bag(bags / "a.bag", "ros1", make_clouds(1, 100), make_wrenches(30))
    root = base / "store"
    res = run("ingest", str(bags), "--store", str(root))
    assert res.returncode == 0, res.stderr
    return root


def wrench_file(store: Path) -> Path:
    [path] = sorted((store / "runs").glob("*/wrench.parquet"))
    return path


def wrench_rows(store: Path) -> int:
    res = run("query", "SELECT count(*) AS n FROM wrench", "--store", str(store), "--format", "json")
    assert res.returncode == 0, res.stderr
    return int(json.loads(res.stdout)[0]["n"])


ATTACKS = {
    "copy into the store": "COPY (SELECT * FROM wrench WHERE false) TO '{wrench}' (FORMAT parquet)",
    "copy to tmp": "COPY (SELECT * FROM wrench) TO '{outside}/wrench.csv'",
    "attach": "ATTACH '{outside}/other.duckdb' AS other",
    "install": "INSTALL httpfs",
    "load": "LOAD httpfs",
    "read /etc/passwd": "SELECT * FROM read_csv('/etc/passwd')",
    "read parquet outside": "SELECT * FROM read_parquet('{outside}/*.parquet')",
    "undo the lock": "SET enable_external_access = true",
    "create table": "CREATE TABLE t AS SELECT * FROM wrench",
    "insert": "INSERT INTO wrench SELECT * FROM wrench",
    "delete": "DELETE FROM wrench",
    "a second statement": "SELECT 1; COPY (SELECT 1 AS a) TO '{outside}/second.csv'",
}


@pytest.mark.parametrize("sql", ATTACKS.values(), ids=ATTACKS.keys())
def test_an_attack_is_refused_in_one_line_and_the_store_is_unchanged(
        store: Path, tmp_path: Path, sql: str) -> None:
    outside = tmp_path / "outside"
    outside.mkdir()
    before = snapshot(store)
    res = run("query", sql.format(wrench=wrench_file(store), outside=outside), "--store", str(store))
    assert res.returncode == 2, res.stdout + res.stderr
    assert res.stdout == ""
    [line] = res.stderr.splitlines()
    assert line.startswith("workbench: error: ")
    assert "--allow-write" in line
    assert "Traceback" not in res.stderr
    assert snapshot(store) == before
    assert list(outside.iterdir()) == []


def test_the_store_still_reads_the_same_after_the_attempts(store: Path) -> None:
    before = snapshot(store)
    run("query", f"COPY (SELECT * FROM wrench WHERE false) TO '{wrench_file(store)}' (FORMAT parquet)",
        "--store", str(store))
    assert snapshot(store) == before
    assert wrench_rows(store) == 30


def test_allow_write_lets_copy_write_outside_the_store(store: Path, tmp_path: Path) -> None:
    out = tmp_path / "wrench.csv"
    before = snapshot(store)
    res = run("query", f"COPY (SELECT * FROM wrench) TO '{out}' (HEADER)", "--store", str(store),
              "--allow-write")
    assert res.returncode == 0, res.stderr
    assert len(out.read_text().splitlines()) == 31
    assert snapshot(store) == before


def test_the_help_documents_the_risk_of_allow_write() -> None:
    res = run("query", "--help")
    assert res.returncode == 0
    assert "--allow-write" in res.stdout
    assert "overwrite" in res.stdout
