"""Cache of input identities -> run id, so re-ingesting an unchanged bag skips hashing it.

An input is identified cheaply by (real path, size, mtime); the run id is the content hash the app
computed the first time. The cache is a small SQLite file; every call opens its own connection with
a busy timeout, so concurrent ingests (processes or threads) can read and write it safely.
"""

from __future__ import annotations

import os
import sqlite3
import time
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from workbench.core.errors import StoreError

__all__ = ["InputCache", "InputKey"]

_BUSY_TIMEOUT_S: Final = 60.0
_CREATE = """
CREATE TABLE IF NOT EXISTS inputs (
    realpath TEXT NOT NULL,
    size_bytes INTEGER NOT NULL,
    mtime_ns INTEGER NOT NULL,
    run_id TEXT NOT NULL,
    remembered_ns INTEGER NOT NULL,
    PRIMARY KEY (realpath, size_bytes, mtime_ns)
)
"""


@dataclass(frozen=True, slots=True)
class InputKey:
    """What identifies an input without reading it: real path, size (bytes) and mtime (ns)."""

    realpath: str
    size_bytes: int
    mtime_ns: int

    @classmethod
    def of(cls, path: Path) -> InputKey:
        """Key of a file, or of a directory (rosbag2): total size and latest mtime of the files inside."""
        real = Path(os.path.realpath(path))
        try:
            st = real.stat()
            if not real.is_dir():
                return cls(str(real), st.st_size, st.st_mtime_ns)
            size, mtime = 0, st.st_mtime_ns
            for entry in sorted(real.rglob("*")):
                est = entry.stat()
                if entry.is_file():
                    size += est.st_size
                mtime = max(mtime, est.st_mtime_ns)
            return cls(str(real), size, mtime)
        except OSError as err:
            raise StoreError(f"cannot stat input {path} ({err.strerror})") from err


class InputCache:
    """The ``inputs.sqlite`` file of one store."""

    def __init__(self, path: Path, *, readonly: bool = False) -> None:
        self.path = path
        self.readonly = readonly

    def _connect(self) -> sqlite3.Connection:
        con = sqlite3.connect(self.path, timeout=_BUSY_TIMEOUT_S, isolation_level=None)
        con.execute(f"PRAGMA busy_timeout = {int(_BUSY_TIMEOUT_S * 1000)}")
        return con

    def lookup(self, key: InputKey) -> str | None:
        """The run id remembered for ``key``, or None."""
        if not self.path.exists():
            return None
        try:
            with closing(self._connect()) as con:
                row = con.execute(
                    "SELECT run_id FROM inputs WHERE realpath = ? AND size_bytes = ? AND mtime_ns = ?",
                    (key.realpath, key.size_bytes, key.mtime_ns),
                ).fetchone()
        except sqlite3.OperationalError as err:
            if "no such table" in str(err):
                return None
            raise StoreError(f"cannot read the input cache {self.path} ({err})") from err
        except sqlite3.DatabaseError as err:
            msg = f"cannot read the input cache {self.path} ({err}); delete it to rebuild"
            raise StoreError(msg) from err
        return None if row is None else str(row[0])

    def path_of(self, run_id: str) -> str | None:
        """The most recently remembered input path of ``run_id``, or None."""
        if not self.path.exists():
            return None
        try:
            with closing(self._connect()) as con:
                row = con.execute("SELECT realpath FROM inputs WHERE run_id = ? ORDER BY rowid DESC LIMIT 1",
                                  (run_id,)).fetchone()
        except sqlite3.DatabaseError:
            return None  # a damaged cache: the check reports it
        return None if row is None else str(row[0])

    def remember(self, key: InputKey, run_id: str) -> None:
        """Remember ``key -> run_id`` (replacing an older entry for the same key)."""
        if self.readonly:
            raise StoreError(f"the input cache {self.path} belongs to a store opened read-only")
        try:
            with closing(self._connect()) as con:
                # One transaction: in a new store the table is made in the commit of the first entry
                # (each commit costs its fsyncs). Closing rolls back a failure.
                con.execute("BEGIN IMMEDIATE")
                con.execute(_CREATE)
                con.execute(
                    "INSERT OR REPLACE INTO inputs VALUES (?, ?, ?, ?, ?)",
                    (key.realpath, key.size_bytes, key.mtime_ns, run_id, time.time_ns()),
                )
                con.execute("COMMIT")
        except sqlite3.DatabaseError as err:
            raise StoreError(f"cannot write the input cache {self.path} ({err})") from err

    def forget_run(self, run_id: str) -> None:
        """Drop every entry that points at ``run_id``."""
        if self.readonly or not self.path.exists():
            return
        try:
            with closing(self._connect()) as con:
                con.execute(_CREATE)
                con.execute("DELETE FROM inputs WHERE run_id = ?", (run_id,))
        except sqlite3.DatabaseError as err:
            raise StoreError(f"cannot write the input cache {self.path} ({err})") from err
