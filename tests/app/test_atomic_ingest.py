"""Ingest is atomic and safe to run concurrently: kills and races never leave a half-written run."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from factories import make_clouds, make_wrenches, write_bag

from workbench.store import Store

TABLES = ("runs", "topics", "frames", "wrench", "clouds", "tf", "poses")
VOLATILE = {"ingested_at_ns"}


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "workbench", *args]


def _snapshot(root: Path) -> dict[str, list[dict[str, object]]]:
    store = Store.open(root)
    out = {}
    for table in TABLES:
        rows = store.query(f"SELECT * FROM {table}").to_pylist()
        cleaned = [{k: v for k, v in r.items() if k not in VOLATILE} for r in rows]
        out[table] = sorted(cleaned, key=repr)
    return out


@pytest.mark.slow
def test_killing_ingest_midway_then_ingesting_again_gives_the_same_tables(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "big_db3", "ros2-sqlite3", make_clouds(80, 100_000, seed=5),
                    make_wrenches(4000, seed=5))
    killed, clean = tmp_path / "killed", tmp_path / "clean"
    proc = subprocess.Popen(_cli("ingest", str(bag), "--store", str(killed), "--no-features"),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    staging = killed / "staging"
    while time.monotonic() < deadline:
        if staging.is_dir() and any(p.is_file() and p.stat().st_size > 0 for p in staging.rglob("*.parquet")):
            break
        time.sleep(0.01)
    still_running = proc.poll() is None
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert still_running, "ingest finished before it could be killed: make the bag bigger"

    assert Store.open(killed).run_ids() == []
    again = subprocess.run(_cli("ingest", str(bag), "--store", str(killed), "--no-features"),
                           capture_output=True, text=True, check=False)
    assert again.returncode == 0, again.stderr
    subprocess.run(_cli("ingest", str(bag), "--store", str(clean), "--no-features"), check=True,
                   capture_output=True)
    assert _snapshot(killed) == _snapshot(clean)
    assert not any((killed / "staging").rglob("*.parquet"))


def test_two_ingest_processes_on_one_store_store_each_run_once(tmp_path: Path) -> None:
    bags = tmp_path / "bags"
    bags.mkdir()
    for i in range(4):
        write_bag(bags / f"run{i}.bag", "ros1", make_clouds(3, 2000, seed=i), make_wrenches(200, seed=i))
    store = tmp_path / "store"
    procs = [subprocess.Popen(_cli("ingest", str(bags), "--store", str(store), "--no-features"),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    outs = [p.communicate(timeout=120) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    snap = _snapshot(store)
    assert len(snap["runs"]) == 4
    assert len(snap["frames"]) == 12
    assert len(snap["wrench"]) == 800
