"""The label event log: append-only events in ``<store>/labels.sqlite``; current labels derived from it.

Every change of one label field of one run is an event (who, when, which field, the new value and
the value it replaced). Nothing is ever updated or deleted (triggers refuse it); the current label
of a run is its latest event per field, and undo is one more event that restores the value an
earlier event replaced. Events written together (one ``label set``, one CSV import, one click on
the web page) share a batch id.

The file is SQLite in WAL mode because several processes write labels at once (the command line,
the web page's server, parallel jobs): each write is one ``BEGIN IMMEDIATE`` transaction, and
writers wait for each other (busy timeout) instead of failing. Concurrency is optimistic: a writer
may pass the version (last event id) of each run it saw; the write goes ahead anyway (the later
write wins and both are in the history) and the result lists the events the writer had not seen,
so a stale form can be told so.

The store checks the structure of values (field names, types, a window's order); which values are
allowed (the vocabulary) is the label layer's business.
"""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import closing, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, Literal, cast

import pyarrow as pa

from workbench.core.errors import StoreError
from workbench.store.layout import check_name

__all__ = [
    "LABELS_SCHEMA_VERSION",
    "LABEL_FIELDS",
    "LABEL_VIEW_COLUMNS",
    "Label",
    "LabelChange",
    "LabelEvent",
    "LabelField",
    "LabelLog",
    "LabelValue",
    "WriteResult",
    "check_change",
    "label_view_schema",
    "labels_document",
]

LABELS_SCHEMA_VERSION: Final = 1

LabelField = Literal["terrain", "rock", "outcome", "valid", "window", "note"]
LABEL_FIELDS: Final[tuple[LabelField, ...]] = ("terrain", "rock", "outcome", "valid", "window", "note")
_TEXT_FIELDS: Final = frozenset({"terrain", "rock", "outcome", "note"})

LabelValue = str | bool | tuple[int, int] | None
"""A field's value: text (terrain, rock, outcome, note), bool (valid), (start_ns, end_ns) (window);
None means unset."""

_BUSY_TIMEOUT_S: Final = 60.0
_MAX_TEXT: Final = 10_000
_INT64_MAX: Final = 2**63 - 1

_DDL: Final = (
    "CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)",
    """CREATE TABLE IF NOT EXISTS batches (
        id INTEGER PRIMARY KEY AUTOINCREMENT,
        author TEXT NOT NULL,
        at_ns INTEGER NOT NULL,
        source TEXT NOT NULL,
        client_key TEXT UNIQUE
    )""",
    """CREATE TABLE IF NOT EXISTS events (
        id INTEGER PRIMARY KEY AUTOINCREMENT,
        batch_id INTEGER NOT NULL REFERENCES batches (id),
        run_id TEXT NOT NULL,
        field TEXT NOT NULL,
        value TEXT,
        previous TEXT,
        author TEXT NOT NULL,
        at_ns INTEGER NOT NULL,
        undoes INTEGER REFERENCES events (id)
    )""",
    "CREATE INDEX IF NOT EXISTS events_by_run ON events (run_id, field, id)",
    "CREATE UNIQUE INDEX IF NOT EXISTS events_undone_once ON events (undoes) WHERE undoes IS NOT NULL",
    *(f"""CREATE TRIGGER IF NOT EXISTS {table}_append_only_{op.lower()} BEFORE {op} ON {table}
          BEGIN SELECT RAISE(ABORT, 'label {table} are append-only'); END"""
      for table in ("events", "batches") for op in ("UPDATE", "DELETE")),
)

# (name, SQLite type, description) of the two tables, for the schema document
_EVENT_COLUMNS: Final = (
    ("id", "INTEGER", "event id, increasing in commit order; the version of a run is its largest event id"),
    ("batch_id", "INTEGER", "batch the event was written in (events of one command or request)"),
    ("run_id", "TEXT", "run the label belongs to (content hash of the input)"),
    ("field", "TEXT", "label field: " + ", ".join(LABEL_FIELDS)),
    ("value", "TEXT", "new value as JSON (string, boolean, or [start_ns, end_ns] for window); NULL: unset"),
    ("previous", "TEXT", "value the event replaced, as JSON; NULL: it was unset"),
    ("author", "TEXT", "who wrote the event"),
    ("at_ns", "INTEGER", "wall-clock time of the write, since the Unix epoch (ns)"),
    ("undoes", "INTEGER", "id of the event this event reverts; NULL for ordinary changes"),
)
_BATCH_COLUMNS: Final = (
    ("id", "INTEGER", "batch id"),
    ("author", "TEXT", "who wrote the batch"),
    ("at_ns", "INTEGER", "wall-clock time of the write, since the Unix epoch (ns)"),
    ("source", "TEXT", "what wrote it: 'cli set', 'import <file>', 'web', 'undo', ..."),
    ("client_key", "TEXT", "request id a client sent so that a retried request is not applied twice"),
)

LABEL_VIEW_COLUMNS: Final[tuple[tuple[str, pa.DataType, bool, str], ...]] = (
    ("run_id", pa.string(), False, "run the label belongs to"),
    ("terrain", pa.string(), True, "terrain type (see schemas/labels/vocabulary); null when unset"),
    ("rock", pa.string(), True, "rock id; null when unset"),
    ("outcome", pa.string(), True, "push outcome: moved, not_moved, unclear, ...; null when unset"),
    ("valid", pa.bool_(), False, "false when the run is excluded from fitting; true unless set false"),
    ("window_start_ns", pa.int64(), True, "start of the hand-set push window, since the Unix epoch (ns)"),
    ("window_end_ns", pa.int64(), True, "end of the hand-set push window, since the Unix epoch (ns)"),
    ("note", pa.string(), True, "free-text note; null when unset"),
    ("updated_at_ns", pa.int64(), False, "time of the run's latest label event (ns)"),
    ("author", pa.string(), False, "author of the run's latest label event"),
    ("version", pa.int64(), False, "id of the run's latest label event"),
)
"""Columns of the ``labels`` DuckDB view: name, Arrow type, nullable, meaning."""


def label_view_schema() -> pa.Schema:
    """Arrow schema of the ``labels`` view (one row per labelled run)."""
    return pa.schema([pa.field(n, t, nullable=null) for n, t, null, _ in LABEL_VIEW_COLUMNS])


@dataclass(frozen=True, slots=True)
class LabelChange:
    """A requested change: set ``field`` of ``run_id`` to ``value`` (None unsets it)."""

    run_id: str
    field: LabelField
    value: LabelValue


@dataclass(frozen=True, slots=True)
class LabelEvent:
    """One stored event (see the module docstring); ``undoes`` is the id of the event it reverts."""

    id: int
    batch_id: int
    run_id: str
    field: LabelField
    value: LabelValue
    previous: LabelValue
    author: str
    at_ns: int
    undoes: int | None = None


@dataclass(frozen=True, slots=True)
class Label:
    """The current label of one run: the latest value of every field (None: unset).

    ``valid`` is None when never set (readers treat that as valid); ``version`` is the id of the
    run's latest event (0 when it has none), ``updated_at_ns`` and ``author`` are that event's.
    """

    run_id: str
    terrain: str | None = None
    rock: str | None = None
    outcome: str | None = None
    valid: bool | None = None
    window: tuple[int, int] | None = None
    note: str | None = None
    updated_at_ns: int = 0
    author: str = ""
    version: int = 0

    def value(self, name: LabelField) -> LabelValue:
        """The value of one field."""
        value: LabelValue = getattr(self, name)
        return value

    @property
    def is_empty(self) -> bool:
        """True when every field is unset (never labelled, or every change undone)."""
        return all(self.value(f) is None for f in LABEL_FIELDS)


@dataclass(frozen=True, slots=True)
class WriteResult:
    """What a write did.

    ``events``: the events written (changes to the value a field already has are skipped);
    ``versions``: each touched run's version after the write; ``stale``: events of other writers
    the caller had not seen (those after the version it passed), empty when it was up to date or
    passed no version; ``replayed``: the ``client_key`` was used before, so nothing was written and
    ``events`` are the ones that first request wrote.
    """

    batch_id: int | None
    events: tuple[LabelEvent, ...] = ()
    versions: Mapping[str, int] = field(default_factory=dict)
    stale: tuple[LabelEvent, ...] = ()
    replayed: bool = False


def _encode(value: LabelValue) -> str | None:
    if value is None:
        return None
    if isinstance(value, tuple):
        return json.dumps(list(value))
    return json.dumps(value)


def _decode(text: str | None) -> LabelValue:
    if text is None:
        return None
    value = json.loads(text)
    if isinstance(value, list):
        return (int(value[0]), int(value[1]))
    if isinstance(value, bool | str):
        return value
    raise StoreError(f"label value {text!r} in the label database has an unknown type")


def check_change(change: LabelChange) -> LabelChange:
    """Return ``change`` if its run id, field and value type are well formed, else raise StoreError."""
    check_name("run id", change.run_id)
    name, value = change.field, change.value
    if name not in LABEL_FIELDS:
        raise StoreError(f"unknown label field {name!r} (fields: {', '.join(LABEL_FIELDS)})")
    if value is None:
        return change
    if name in _TEXT_FIELDS:
        if not isinstance(value, str):
            raise StoreError(f"label {name!r} must be text; got {value!r}")
        if len(value) > _MAX_TEXT:
            raise StoreError(f"label {name!r} is {len(value)} characters long; at most {_MAX_TEXT} fit")
    elif name == "valid":
        if not isinstance(value, bool):
            raise StoreError(f"label 'valid' must be true or false; got {value!r}")
    else:
        ok = (isinstance(value, tuple) and len(value) == 2
              and all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= _INT64_MAX for v in value))
        if not ok:
            raise StoreError(f"label 'window' must be two integer times (start_ns, end_ns); got {value!r}")
        assert isinstance(value, tuple)
        if value[0] >= value[1]:
            raise StoreError(f"label 'window' must start before it ends; got start_ns {value[0]} >= end_ns "
                             f"{value[1]}")
    return change


def _event(row: Any) -> LabelEvent:
    eid, batch, run_id, name, value, previous, author, at_ns, undoes = row
    return LabelEvent(int(eid), int(batch), str(run_id), cast("LabelField", name), _decode(value),
                      _decode(previous), str(author), int(at_ns), None if undoes is None else int(undoes))


_EVENT_SELECT: Final = ("SELECT id, batch_id, run_id, field, value, previous, author, at_ns, undoes "
                        "FROM events")


class LabelLog:
    """The label database of one store (``labels.sqlite``; see the module docstring).

    Every call opens its own connection, so one object may be shared by threads, and any number of
    processes may write the same file. The file and its tables are made on the first write; reading
    a store that has no labels yet gives empty answers.
    """

    def __init__(self, path: Path, *, readonly: bool = False) -> None:
        self.path = Path(path)
        self.readonly = readonly

    # -- connections -----------------------------------------------------------------------------

    def _connect(self, *, immutable: bool = False) -> sqlite3.Connection:
        try:
            if self.readonly:
                uri = self.path.resolve().as_uri() + ("?immutable=1" if immutable else "?mode=ro")
                con = sqlite3.connect(uri, uri=True, timeout=_BUSY_TIMEOUT_S, isolation_level=None)
            else:
                con = sqlite3.connect(self.path, timeout=_BUSY_TIMEOUT_S, isolation_level=None)
            con.execute(f"PRAGMA busy_timeout = {int(_BUSY_TIMEOUT_S * 1000)}")
            if not self.readonly:
                _enter_wal(con)
                con.execute("PRAGMA synchronous = FULL")  # hand-entered labels: survive a power cut
                con.execute("PRAGMA foreign_keys = ON")
        except sqlite3.DatabaseError as err:
            raise StoreError(f"cannot open the label database {self.path} ({err})") from err
        return con

    @contextmanager
    def _reading(self) -> Iterator[sqlite3.Connection | None]:
        """A connection for reading, or None when there is no label database yet."""
        if not self.path.exists():
            yield None
            return
        try:
            con = self._connect()
            try:
                found = con.execute("SELECT 1 FROM sqlite_master WHERE name = 'events'").fetchone()
            except sqlite3.OperationalError:
                if not self.readonly:
                    raise
                # a read-only folder: WAL readers need to create the -shm file, so read the file as is
                con.close()
                con = self._connect(immutable=True)
                found = con.execute("SELECT 1 FROM sqlite_master WHERE name = 'events'").fetchone()
            with closing(con):
                if found is None:
                    yield None
                    return
                self._check_version(con)
                yield con
        except sqlite3.DatabaseError as err:
            raise StoreError(f"cannot read the label database {self.path} ({err})") from err

    @contextmanager
    def _writing(self) -> Iterator[sqlite3.Connection]:
        """One ``BEGIN IMMEDIATE`` transaction: committed on success, rolled back on any error."""
        if self.readonly:
            raise StoreError(f"the label database {self.path} belongs to a store opened read-only")
        try:
            with closing(self._connect()) as con:
                if con.execute("SELECT 1 FROM sqlite_master WHERE name = 'events'").fetchone() is None:
                    # The tables and the schema version appear in one transaction: a reader never
                    # sees the events table of a database whose version is not written yet. (Only
                    # when they are missing: the DDL inside every write held the lock longer and
                    # starved the web page's writes under load.)
                    con.execute("BEGIN IMMEDIATE")
                    try:
                        for statement in _DDL:
                            con.execute(statement)
                        con.execute("INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)",
                                    (str(LABELS_SCHEMA_VERSION),))
                    except BaseException:
                        con.execute("ROLLBACK")
                        raise
                    con.execute("COMMIT")
                self._check_version(con)
                con.execute("BEGIN IMMEDIATE")
                try:
                    yield con
                except BaseException:
                    con.execute("ROLLBACK")
                    raise
                con.execute("COMMIT")
        except sqlite3.DatabaseError as err:
            raise StoreError(f"cannot write the label database {self.path} ({err})") from err

    def _check_version(self, con: sqlite3.Connection) -> None:
        row = con.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
        found = None if row is None else row[0]
        if found != str(LABELS_SCHEMA_VERSION):
            raise StoreError(f"the label database {self.path} has schema version {found}, but this workbench "
                             f"reads version {LABELS_SCHEMA_VERSION}; use the workbench that wrote it, or "
                             "export its labels there and import them here")

    # -- reading ---------------------------------------------------------------------------------

    def version(self, run_id: str | None = None) -> int:
        """Id of the latest event (of ``run_id``, or of any run); 0 when there is none."""
        with self._reading() as con:
            if con is None:
                return 0
            if run_id is None:
                row = con.execute("SELECT max(id) FROM events").fetchone()
            else:
                row = con.execute("SELECT max(id) FROM events WHERE run_id = ?", (run_id,)).fetchone()
        return int(row[0] or 0)

    def history(self, run_id: str | None = None, *, after: int = 0) -> list[LabelEvent]:
        """Events (of ``run_id``, or of every run) with an id above ``after``, oldest first."""
        with self._reading() as con:
            if con is None:
                return []
            if run_id is None:
                rows = con.execute(f"{_EVENT_SELECT} WHERE id > ? ORDER BY id", (after,)).fetchall()
            else:
                rows = con.execute(f"{_EVENT_SELECT} WHERE run_id = ? AND id > ? ORDER BY id",
                                   (run_id, after)).fetchall()
        return [_event(r) for r in rows]

    def current(self, run_ids: Sequence[str] | None = None) -> dict[str, Label]:
        """The current label of every run that has events (or of ``run_ids``: those with events)."""
        with self._reading() as con:
            if con is None:
                return {}
            return _current(con, run_ids)

    def label(self, run_id: str) -> Label:
        """The current label of one run (all fields unset and version 0 when it has no events)."""
        return self.current([run_id]).get(run_id, Label(run_id))

    def table(self) -> pa.Table:
        """The current labels as an Arrow table with :func:`label_view_schema`, one row per labelled
        run (runs whose every field is unset again are left out), sorted by run id."""
        labels = [lab for _, lab in sorted(self.current().items()) if not lab.is_empty]
        cols: dict[str, list[object]] = {
            "run_id": [lab.run_id for lab in labels],
            "terrain": [lab.terrain for lab in labels],
            "rock": [lab.rock for lab in labels],
            "outcome": [lab.outcome for lab in labels],
            "valid": [lab.valid is not False for lab in labels],
            "window_start_ns": [None if lab.window is None else lab.window[0] for lab in labels],
            "window_end_ns": [None if lab.window is None else lab.window[1] for lab in labels],
            "note": [lab.note for lab in labels],
            "updated_at_ns": [lab.updated_at_ns for lab in labels],
            "author": [lab.author for lab in labels],
            "version": [lab.version for lab in labels],
        }
        return pa.Table.from_pydict(cols, schema=label_view_schema())

    # -- writing ---------------------------------------------------------------------------------

    def write(self, changes: Sequence[LabelChange], *, author: str, source: str,
              expected: Mapping[str, int] | None = None, client_key: str | None = None) -> WriteResult:
        """Apply ``changes`` in one transaction (all or nothing), in order.

        A change to the value a field already has writes no event. ``expected`` maps run ids to the
        version the caller saw; events after it come back in ``stale`` (the write happens anyway).
        A ``client_key`` used before makes this a replay: nothing is written, the first request's
        events come back. Raises StoreError for malformed changes (nothing is written).
        """
        checked = [check_change(c) for c in changes]
        if not author or not source:
            raise StoreError("a label write needs an author and a source")
        with self._writing() as con:
            if client_key is not None:
                row = con.execute("SELECT id FROM batches WHERE client_key = ?", (client_key,)).fetchone()
                if row is not None:
                    batch = int(row[0])
                    rows = con.execute(f"{_EVENT_SELECT} WHERE batch_id = ? ORDER BY id", (batch,)).fetchall()
                    events = tuple(_event(r) for r in rows)
                    return WriteResult(batch, events, _versions(con, {e.run_id for e in events}), (), True)
            stale = _stale(con, expected or {})
            runs = sorted({c.run_id for c in checked} | set(expected or {}))
            labels = _current(con, runs)
            now: dict[tuple[str, str], LabelValue] = {
                (lab.run_id, f): lab.value(f) for lab in labels.values() for f in LABEL_FIELDS}
            at_ns = time.time_ns()
            batch_id: int | None = None
            written: list[LabelEvent] = []
            for change in checked:
                key = (change.run_id, change.field)
                previous = now.get(key)
                if previous == change.value:
                    continue
                if batch_id is None:
                    batch_id = _new_batch(con, author, at_ns, source, client_key)
                written.append(_insert(con, batch_id, change, previous, author, at_ns, None))
                now[key] = change.value
            return WriteResult(batch_id, tuple(written), _versions(con, set(runs)), stale)

    def undo(self, run_id: str, *, author: str, expected: int | None = None) -> WriteResult:
        """Revert the latest change of ``run_id`` that is not undone yet (one batch's events of that run).

        Undo events restore the values the reverted events replaced; they are never undone
        themselves, so repeating undo walks further back. With nothing left to undo the result has
        no events. ``expected``: the run's version the caller saw (see :meth:`write`).
        """
        check_name("run id", run_id)
        with self._writing() as con:
            stale = _stale(con, {run_id: expected} if expected is not None else {})
            row = con.execute(
                "SELECT batch_id FROM events e WHERE run_id = ? AND undoes IS NULL AND NOT EXISTS "
                "(SELECT 1 FROM events u WHERE u.undoes = e.id) ORDER BY id DESC LIMIT 1", (run_id,)
            ).fetchone()
            if row is None:
                return WriteResult(None, (), _versions(con, {run_id}), stale)
            targets = [_event(r) for r in con.execute(
                f"{_EVENT_SELECT} e WHERE run_id = ? AND batch_id = ? AND undoes IS NULL AND NOT EXISTS "
                "(SELECT 1 FROM events u WHERE u.undoes = e.id) ORDER BY id DESC", (run_id, int(row[0])))]
            label = _current(con, [run_id]).get(run_id, Label(run_id))
            now = {f: label.value(f) for f in LABEL_FIELDS}
            at_ns = time.time_ns()
            batch_id = _new_batch(con, author, at_ns, "undo", None)
            written = []
            for target in targets:
                change = LabelChange(run_id, target.field, target.previous)
                written.append(_insert(con, batch_id, change, now[target.field], author, at_ns, target.id))
                now[target.field] = target.previous
            return WriteResult(batch_id, tuple(written), _versions(con, {run_id}), stale)


def _enter_wal(con: sqlite3.Connection) -> None:
    """Switch the file to WAL mode (persistent), waiting for other connections doing the same.

    Changing the journal mode of a new file takes an exclusive lock that SQLite's busy handler does
    not wait for, so several processes or threads opening a fresh label database at once can get
    "database is locked" here; retry until the busy timeout instead of losing the write.
    """
    deadline = time.monotonic() + _BUSY_TIMEOUT_S
    delay = 0.001
    while True:
        try:
            con.execute("PRAGMA journal_mode = WAL")
            return
        except sqlite3.OperationalError as err:
            if ("locked" not in str(err) and "busy" not in str(err)) or time.monotonic() > deadline:
                raise
            time.sleep(delay)
            delay = min(delay * 2, 0.05)


def _new_batch(con: sqlite3.Connection, author: str, at_ns: int, source: str, client_key: str | None) -> int:
    cur = con.execute("INSERT INTO batches (author, at_ns, source, client_key) VALUES (?, ?, ?, ?)",
                      (author, at_ns, source, client_key))
    assert cur.lastrowid is not None
    return int(cur.lastrowid)


def _insert(con: sqlite3.Connection, batch_id: int, change: LabelChange, previous: LabelValue, author: str,
            at_ns: int, undoes: int | None) -> LabelEvent:
    cur = con.execute(
        "INSERT INTO events (batch_id, run_id, field, value, previous, author, at_ns, undoes) "
        "VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
        (batch_id, change.run_id, change.field, _encode(change.value), _encode(previous), author, at_ns,
         undoes))
    assert cur.lastrowid is not None
    return LabelEvent(int(cur.lastrowid), batch_id, change.run_id, change.field, change.value, previous,
                      author, at_ns, undoes)


def _versions(con: sqlite3.Connection, run_ids: set[str]) -> dict[str, int]:
    out = {}
    for rid in sorted(run_ids):
        row = con.execute("SELECT max(id) FROM events WHERE run_id = ?", (rid,)).fetchone()
        out[rid] = int(row[0] or 0)
    return out


def _stale(con: sqlite3.Connection, expected: Mapping[str, int]) -> tuple[LabelEvent, ...]:
    missed: list[LabelEvent] = []
    for rid, seen in sorted(expected.items()):
        if isinstance(seen, bool) or not isinstance(seen, int) or seen < 0:
            raise StoreError(f"expected version of run {rid!r} must be a non-negative integer; got {seen!r}")
        rows = con.execute(f"{_EVENT_SELECT} WHERE run_id = ? AND id > ? ORDER BY id", (rid, seen)).fetchall()
        missed.extend(_event(r) for r in rows)
    return tuple(missed)


def _current(con: sqlite3.Connection, run_ids: Sequence[str] | None) -> dict[str, Label]:
    sql = ("SELECT e.run_id, e.field, e.value, e.author, e.at_ns, e.id FROM events e JOIN "
           "(SELECT run_id, field, max(id) AS id FROM events {where} GROUP BY run_id, field) m "
           "ON e.id = m.id ORDER BY e.id")
    if run_ids is None:
        rows = con.execute(sql.format(where="")).fetchall()
    else:
        rows = []
        ids = list(run_ids)
        for start in range(0, len(ids), 500):  # stay below SQLite's parameter limit
            chunk = ids[start:start + 500]
            marks = ", ".join("?" * len(chunk))
            rows += con.execute(sql.format(where=f"WHERE run_id IN ({marks})"), chunk).fetchall()
    values: dict[str, dict[str, LabelValue]] = {}
    latest: dict[str, tuple[int, str, int]] = {}
    for run_id, name, value, author, at_ns, eid in rows:
        values.setdefault(run_id, {})[name] = _decode(value)
        if run_id not in latest or eid > latest[run_id][0]:
            latest[run_id] = (int(eid), str(author), int(at_ns))
    out: dict[str, Label] = {}
    for rid, vals in values.items():
        eid, author, at_ns = latest[rid]
        out[rid] = Label(rid, terrain=_text(vals.get("terrain")), rock=_text(vals.get("rock")),
                         outcome=_text(vals.get("outcome")), valid=_flag(vals.get("valid")),
                         window=_window(vals.get("window")), note=_text(vals.get("note")),
                         updated_at_ns=at_ns, author=author, version=eid)
    return out


def _text(value: LabelValue) -> str | None:
    return value if isinstance(value, str) else None


def _flag(value: LabelValue) -> bool | None:
    return value if isinstance(value, bool) else None


def _window(value: LabelValue) -> tuple[int, int] | None:
    return value if isinstance(value, tuple) else None


def labels_document() -> dict[str, object]:
    """JSON-ready description of the label database and the ``labels`` view (schemas/labels)."""
    return {
        "name": "labels",
        "version": LABELS_SCHEMA_VERSION,
        "description": ("append-only label events in <store>/labels.sqlite (SQLite, WAL); the current label "
                        "of a run is its latest event per field; undo is an event that restores an earlier "
                        "value; UPDATE and DELETE are refused by triggers"),
        "fields": list(LABEL_FIELDS),
        "tables": {
            "events": [{"name": n, "type": t, "description": d} for n, t, d in _EVENT_COLUMNS],
            "batches": [{"name": n, "type": t, "description": d} for n, t, d in _BATCH_COLUMNS],
        },
        "view": {
            "name": "labels",
            "description": "current labels, one row per labelled run, registered in every DuckDB connection "
                           "of the store (a snapshot taken when the connection opens)",
            "columns": [{"name": n, "type": str(t), "nullable": null, "description": d}
                        for n, t, null, d in LABEL_VIEW_COLUMNS],
        },
    }
