"""Fixtures for the store tests: a fresh store, rows for any table, and a worker process runner."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from workbench.store import TABLES, Store, TableSchema

WORKER = Path(__file__).with_name("store_worker.py")
T0_NS = 1_700_000_000_000_000_000


@pytest.fixture
def store(tmp_path: Path) -> Store:
    return Store.open(tmp_path / "store", create=True)


def make_rows(table: str, n: int, *, run_id: str = "run-a", config_hash: str = "cfg1",
              seed: int = 0) -> tuple[dict[str, object], pa.Table]:
    """Rows for ``table`` as a caller would pass them (numpy, lists) and the table they must read as.

    Integers come as int64 and floats as float64 whatever the column type (the store casts); nullable
    columns hold some nulls (NaN for floats).
    """
    schema: TableSchema = TABLES[table]
    rng = np.random.default_rng(seed)
    given: dict[str, object] = {}
    expected: dict[str, list[object]] = {}
    for col in schema.columns:
        name, kind = col.name, col.type
        nulls = np.arange(n) % 3 == 1 if col.nullable else np.zeros(n, dtype=bool)
        if name == "run_id":
            values: list[object] = [run_id] * n
            given[name] = np.array(values)
        elif name == "config_hash":
            values = [config_hash] * n
            given[name] = values
        elif pa.types.is_string(kind):
            values = [None if nulls[i] else f"{name}-{i % 4}" for i in range(n)]
            given[name] = values
        elif pa.types.is_list(kind):
            values = [[f"warning {j}" for j in range(i % 3)] for i in range(n)]
            given[name] = values
        elif pa.types.is_boolean(kind):
            flags = rng.random(n) < 0.5
            values = flags.tolist()
            given[name] = flags
        elif pa.types.is_integer(kind):
            ints = (T0_NS + np.arange(n, dtype=np.int64) * 1_000 if name.endswith("_ns")
                    else rng.integers(0, 100_000, n, dtype=np.int64))
            values = [None if nulls[i] else int(v) for i, v in enumerate(ints)]
            given[name] = values if col.nullable else ints
        else:
            floats = rng.normal(0.0, 3.0, n)
            values = [None if nulls[i] else float(v) for i, v in enumerate(floats)]
            given[name] = np.where(nulls, np.nan, floats)
        expected[name] = values
    arrays = {k: pa.array(v, type=schema.schema.field(k).type) for k, v in expected.items()}
    want = pa.Table.from_pydict(arrays, schema=schema.schema)
    return given, want


@pytest.fixture
def rows() -> Callable[..., tuple[dict[str, object], pa.Table]]:
    return make_rows


class Worker:
    """A store_worker.py process whose event lines can be awaited."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen([sys.executable, str(WORKER), *args], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []

    def wait_for(self, event: str) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.strip())
            if line.strip() == event:
                return
        raise AssertionError(f"worker ended before {event!r}: {self.lines}; stderr: {self.stderr()}")

    def resume(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write("go\n")
        self.proc.stdin.flush()

    def finish(self) -> list[str]:
        out, err = self.proc.communicate(timeout=120)
        assert self.proc.returncode == 0, err
        self.lines.extend(line.strip() for line in out.splitlines())
        return self.lines

    def stderr(self) -> str:
        return self.proc.stderr.read() if self.proc.stderr else ""


@pytest.fixture
def worker() -> Iterator[Callable[..., Worker]]:
    started: list[Worker] = []

    def start(*args: str) -> Worker:
        w = Worker(*args)
        started.append(w)
        return w

    yield start
    for w in started:
        if w.proc.poll() is None:
            w.proc.kill()
        w.proc.wait()
