"""Verifying a store against what its manifests say it holds (``workbench check``).

Every committed unit (a run, or a run's derived tables under one config hash) has a manifest that
lists its table files and their row counts. :func:`verify_store` reads each manifest and each file's
Parquet footer (cheap: no data pages are read unless ``deep``) and reports every difference as a
:class:`Problem`; it also runs SQLite's integrity check on the label and input databases. It never
writes. Repairing (recomputing a unit from its source) is the app layer's job, since only it knows
how a unit is made; the problem says which unit and what its manifest recorded.
"""

from __future__ import annotations

import json
import sqlite3
import time
from contextlib import closing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import pyarrow as pa
import pyarrow.parquet as pq

from workbench.store import layout
from workbench.store.atomic import fsync_dir
from workbench.store.evaluations import EVALUATIONS_TABLE, EvaluationLog
from workbench.store.lock import FileLock
from workbench.store.models import MODELS_TABLE, ModelRegistry
from workbench.store.schemas import TABLES, tables_in_scope

__all__ = ["Problem", "ProblemKind", "StoreCheck", "set_aside", "verify_store"]

ProblemKind = Literal["manifest", "missing", "unreadable", "rows", "database"]


@dataclass(frozen=True)
class Problem:
    """One way the store differs from what it records.

    ``run_id`` and ``scope_key`` name the unit (``scope_key`` None: the run itself); ``kind`` is
    ``manifest`` (missing or unreadable manifest), ``missing`` (a table file is gone),
    ``unreadable`` (a file that is not valid Parquet: truncated, overwritten), ``rows`` (a row count
    other than recorded) or ``database`` (a SQLite file fails its integrity check)."""

    path: Path
    kind: ProblemKind
    detail: str
    run_id: str | None = None
    scope_key: str | None = None
    table: str | None = None
    provenance: dict[str, object] = field(default_factory=dict, compare=False, repr=False)

    def __str__(self) -> str:
        return f"{self.path}: {self.detail}"


@dataclass(frozen=True)
class StoreCheck:
    """What :func:`verify_store` looked at and found."""

    root: Path
    n_units: int
    n_files: int
    problems: tuple[Problem, ...]

    @property
    def ok(self) -> bool:
        return not self.problems


def _read_manifest(unit: Path) -> dict[str, object] | str:
    path = layout.manifest_path(unit)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return "no manifest.json (the unit was not committed by a workbench writer)"
    except (OSError, ValueError) as err:
        return f"unreadable manifest.json ({err})"
    if not isinstance(doc, dict) or not isinstance(doc.get("tables"), dict):
        return "manifest.json does not list the unit's tables"
    return doc


def _check_table(unit: Path, run_id: str, key: str | None, name: str, entry: object, deep: bool,
                 prov: dict[str, object]) -> Problem | None:
    if not isinstance(entry, dict) or not isinstance(entry.get("file"), str):
        return Problem(layout.manifest_path(unit), "manifest", f"the entry of table {name!r} has no file",
                       run_id, key, name, prov)
    path = unit / str(entry["file"])
    if not path.is_file():
        return Problem(path, "missing", f"table file of {name!r} is missing", run_id, key, name, prov)
    try:
        meta = pq.ParquetFile(path).metadata
        rows = meta.num_rows
        if deep:
            rows = pq.read_table(path).num_rows
    except (OSError, pa.ArrowException) as err:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        return Problem(path, "unreadable", f"not a readable Parquet file ({reason})", run_id, key, name, prov)
    recorded = entry.get("rows")
    if isinstance(recorded, int) and rows != recorded:
        return Problem(path, "rows", f"{rows} rows of {name!r}, the manifest records {recorded}", run_id, key,
                       name, prov)
    return None


def _check_unit(unit: Path, run_id: str, key: str | None, deep: bool) -> tuple[int, list[Problem]]:
    doc = _read_manifest(unit)
    if isinstance(doc, str):
        return 0, [Problem(layout.manifest_path(unit), "manifest", doc, run_id, key)]
    prov = doc.get("provenance")
    prov = prov if isinstance(prov, dict) else {}
    tables = doc["tables"]
    assert isinstance(tables, dict)
    problems = []
    if key is None:  # a run holds every run-scope table (empty ones too)
        problems += [Problem(layout.manifest_path(unit), "manifest", f"table {schema.name!r} is not listed",
                             run_id, key, schema.name, prov)
                     for schema in tables_in_scope("run") if schema.name not in tables]
    for name, entry in sorted(tables.items()):
        if name not in TABLES:
            continue  # a newer table this version does not know; schema checks say so elsewhere
        problem = _check_table(unit, run_id, key, name, entry, deep, prov)
        if problem is not None:
            problems.append(problem)
    return len(tables), problems


def _check_sqlite(path: Path) -> Problem | None:
    if not path.exists():
        return None
    try:
        uri = path.resolve().as_uri() + "?mode=ro"
        with closing(sqlite3.connect(uri, uri=True, timeout=30)) as con:
            rows = con.execute("PRAGMA integrity_check").fetchall()
    except sqlite3.DatabaseError as err:
        return Problem(path, "database", f"not a readable SQLite database ({err})")
    verdict = "; ".join(str(r[0]) for r in rows[:3])
    if verdict != "ok":
        return Problem(path, "database", f"SQLite integrity check failed: {verdict}")
    return None


def verify_store(root: Path, *, deep: bool = False) -> StoreCheck:
    """Check every committed unit of the store at ``root`` against its manifest, and its databases.

    ``deep`` reads every table completely (finds damage inside data pages that a footer check
    cannot: slower, it reads the whole store)."""
    units: list[tuple[Path, str, str | None]] = []
    runs = layout.runs_dir(root)
    if runs.is_dir():
        units += [(d, d.name, None) for d in sorted(runs.iterdir()) if d.is_dir()]
    features = layout.features_dir(root)
    if features.is_dir():
        for key_dir in sorted(features.iterdir()):
            if key_dir.is_dir():
                units += [(d, d.name, key_dir.name) for d in sorted(key_dir.iterdir()) if d.is_dir()]
    problems: list[Problem] = []
    n_files = 0
    for unit, run_id, key in units:
        n, found = _check_unit(unit, run_id, key, deep)
        n_files += n
        problems += found
    for db in (layout.labels_db(root), layout.inputs_db(root)):
        problem = _check_sqlite(db)
        if problem is not None:
            problems.append(problem)
    for path, kind, detail in ModelRegistry(root, readonly=True).check():
        problems.append(Problem(path, kind, detail, table=MODELS_TABLE))
    for path, kind, detail in EvaluationLog(root, readonly=True).check():
        problems.append(Problem(path, kind, detail, table=EVALUATIONS_TABLE))
    return StoreCheck(root, len(units), n_files, tuple(problems))


def set_aside(root: Path, run_id: str, scope_key: str | None) -> Path | None:
    """Move a damaged unit out of the store (to ``damaged/<stem>.<ns>/``, under the unit's lock), so
    that queries no longer see it and it can be computed again; returns where it went (None when
    there was no such unit)."""
    stem = layout.stem_of(run_id, scope_key)
    unit = layout.unit_dir(root, run_id, scope_key)
    lock = FileLock(layout.lock_path(root, stem))
    lock.acquire()
    try:
        if not unit.is_dir():
            return None
        target = layout.damaged_path(root, stem, time.time_ns())
        target.parent.mkdir(parents=True, exist_ok=True)
        unit.rename(target)
        fsync_dir(unit.parent)
        return target
    finally:
        lock.release()
