"""The label use cases: set, show, list, history, undo, import, export, from-names, serve.

Runs are named by id, id prefix, bag name or path (the store's resolver). Every write is one
transaction in the store's label database (all or nothing) and records its author; an error anywhere
in a batch writes nothing.
The vocabulary is the built-in one extended by the ``[labels]`` section of an optional config file.
"""

from __future__ import annotations

import datetime as dt
import getpass
import json
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import pyarrow as pa

from workbench.core import StoreError, UsageError
from workbench.label import (
    REQUIRED_FIELDS,
    LabelDesk,
    LabelInputError,
    LabelServer,
    NamePattern,
    PlannedChange,
    is_loopback,
    label_rows,
    load_vocabulary,
    plan_changes,
    read_label_csv,
    write_label_csv,
)
from workbench.store import RUN_NAMES_VIEW, Label, LabelEvent, LabelValue, Store, write_text_atomic

__all__ = [
    "ChangeReport",
    "NamesReport",
    "SetRequest",
    "default_author",
    "event_record",
    "export_labels",
    "export_labels_to",
    "import_labels",
    "label_history",
    "labels_from_names",
    "list_labels",
    "open_desk",
    "parse_window",
    "serve_labels",
    "set_labels",
    "show_label",
    "undo_label",
]

ExportKind = Literal["csv", "json"]


def default_author() -> str:
    """Who writes labels: ``WORKBENCH_AUTHOR``, else the login name."""
    name = os.environ.get("WORKBENCH_AUTHOR", "").strip()
    if name:
        return name
    try:
        return getpass.getuser() or "unknown"
    except (KeyError, OSError):
        return "unknown"


def open_desk(store_root: Path, config: Path | None = None, *, readonly: bool = False) -> LabelDesk:
    """The labelling desk of an existing store, with the vocabulary of ``config`` ([labels])."""
    vocabulary = load_vocabulary(config)
    return LabelDesk(Store.open(store_root, readonly=readonly), vocabulary)


@dataclass(frozen=True)
class SetRequest:
    """What ``label set`` changes: fields left None stay as they are; ``clear`` unsets fields.

    ``window`` is (START, END) as text: seconds since the run's start (``2.5``) or absolute integer
    nanoseconds with an ``ns`` suffix (``1700000002500000000ns``).
    """

    run: str
    terrain: str | None = None
    rock: str | None = None
    outcome: str | None = None
    valid: bool | None = None
    window: tuple[str, str] | None = None
    note: str | None = None
    clear: tuple[str, ...] = ()


@dataclass(frozen=True)
class ChangeReport:
    """The changes a command planned and, unless ``dry_run``, wrote (with the undo/stale details)."""

    planned: tuple[PlannedChange, ...]
    written: tuple[LabelEvent, ...] = ()
    dry_run: bool = False
    n_runs: int = 0


@dataclass(frozen=True)
class NamesReport:
    """What ``label from-names`` found: the changes and the runs whose names did not match."""

    report: ChangeReport
    matched: int
    unmatched: tuple[str, ...] = field(default_factory=tuple)


def parse_window(texts: Sequence[str], origin_ns: int | None) -> tuple[int, int]:
    """``(start_ns, end_ns)`` from two texts: seconds since ``origin_ns``, or integer nanoseconds with an
    ``ns`` suffix."""
    if len(texts) != 2:
        raise LabelInputError(f"a window is two times START END; got {' '.join(texts)!r}")
    out = []
    for text in texts:
        t = text.strip().lower()
        try:
            if t.endswith("ns"):
                out.append(int(t[:-2]))
                continue
            seconds = float(t)
        except ValueError:
            raise LabelInputError(f"bad window time {text!r}: give seconds since the run's start (2.5) or "
                                  "integer nanoseconds with an 'ns' suffix") from None
        if origin_ns is None:
            raise LabelInputError("the run has no start time; give the window in nanoseconds "
                                  "(e.g. 1700000000ns)")
        if not -1e9 < seconds < 1e9:
            raise LabelInputError(f"bad window time {text!r}: seconds out of range")
        out.append(origin_ns + round(seconds * 1e9))
    return out[0], out[1]


def _write(desk: LabelDesk, planned: Sequence[PlannedChange], *, author: str, source: str,
           dry_run: bool) -> ChangeReport:
    n_runs = len({p.run_id for p in planned})
    if dry_run or not planned:
        return ChangeReport(tuple(planned), (), dry_run, n_runs)
    result = desk.write([p.change() for p in planned], author=author, source=source)
    return ChangeReport(tuple(planned), result.events, False, n_runs)


def _planned(desk: LabelDesk, run_id: str, name: str, values: dict[str, LabelValue]) -> list[PlannedChange]:
    current = desk.label(run_id)
    return [PlannedChange(run_id, name, f, current.value(f), v)  # type: ignore[arg-type]
            for f, v in values.items() if current.value(f) != v]  # type: ignore[arg-type]


def set_labels(store_root: Path, request: SetRequest, *, author: str, config: Path | None = None,
               dry_run: bool = False) -> ChangeReport:
    """Change the labels of one run (``label set``); nothing is written if any value is bad."""
    desk = open_desk(store_root, config)
    info = desk.resolve(request.run)
    vocab = desk.vocabulary
    values: dict[str, LabelValue] = {}
    for name in request.clear:
        vocab.check(name, None)
        values[name] = None
    for name in ("terrain", "rock", "outcome", "note"):
        text = getattr(request, name)
        if text is not None:
            if name in values:
                raise LabelInputError(f"--{name} and --clear {name} contradict each other")
            values[name] = vocab.check(name, text if name == "note" else text.strip())
    if request.valid is not None:
        values["valid"] = vocab.check("valid", request.valid)
    if request.window is not None:
        values["window"] = vocab.check("window", parse_window(request.window, info.start_ns))
    if not values:
        raise UsageError("nothing to set: give --terrain, --rock, --outcome, --valid/--invalid, --window, "
                         "--note or --clear")
    planned = _planned(desk, info.run_id, info.name, values)
    return _write(desk, planned, author=author, source="cli set", dry_run=dry_run)


def _seconds(ns: int | None, origin: int | None) -> float | None:
    return None if ns is None or origin is None else round((ns - origin) / 1e9, 6)


def show_label(store_root: Path, run: str) -> dict[str, object]:
    """The current label of one run with its run info (``label show``)."""
    desk = open_desk(store_root, readonly=True)
    info = desk.resolve(run)
    lab = desk.label(info.run_id)
    start, end = (None, None) if lab.window is None else lab.window
    return {
        "run_id": info.run_id, "name": info.name, "source_path": info.source_path, "health": info.health,
        "terrain": lab.terrain, "rock": lab.rock, "outcome": lab.outcome,
        "valid": lab.valid is not False, "window_start_ns": start, "window_end_ns": end,
        "window_start_s": _seconds(start, info.start_ns), "window_end_s": _seconds(end, info.start_ns),
        "note": lab.note, "labelled": desk.is_labelled(lab), "version": lab.version,
        "updated_at_ns": lab.updated_at_ns or None, "author": lab.author or None,
    }


def list_labels(store_root: Path, *, unlabelled: bool = False, where: str | None = None) -> pa.Table:
    """Every run with its current label (``label list``), by file name.

    ``unlabelled`` keeps runs that miss a required field; ``where`` is a DuckDB condition over the
    listed columns (``terrain = 'flat' AND NOT valid``).
    """
    store = Store.open(store_root, readonly=True)
    done = " AND ".join(f"l.{f} IS NOT NULL" for f in REQUIRED_FIELDS)
    inner = (
        "SELECT r.run_id, n.name, r.health, "
        "l.terrain, l.rock, l.outcome, coalesce(l.valid, true) AS valid, "
        "(l.window_start_ns - r.start_ns) / 1e9 AS window_start_s, "
        "(l.window_end_ns - r.start_ns) / 1e9 AS window_end_s, l.note, (" + done + ") AS labelled, "
        "l.window_start_ns, l.window_end_ns, l.updated_at_ns, l.author, coalesce(l.version, 0) AS version, "
        "r.source_path, r.format, r.duration_s "
        f"FROM runs r JOIN {RUN_NAMES_VIEW} n USING (run_id) LEFT JOIN labels l USING (run_id)"
    )
    conditions = []
    if unlabelled:
        conditions.append("NOT labelled")
    if where:
        conditions.append(f"({where})")
    sql = f"SELECT * FROM ({inner}) AS q"
    if conditions:
        sql += " WHERE " + " AND ".join(conditions)
    sql += " ORDER BY name, run_id"
    try:
        return store.query(sql)
    except StoreError as err:
        if where:
            raise LabelInputError(f"--where {where!r}: {err}") from err
        raise


def _iso(at_ns: int) -> str:
    return dt.datetime.fromtimestamp(at_ns / 1e9, tz=dt.UTC).isoformat(timespec="milliseconds")


def _json_value(value: LabelValue) -> object:
    return list(value) if isinstance(value, tuple) else value


def event_record(event: LabelEvent, name: str | None = None) -> dict[str, object]:
    """One event as plain data: run_id, field, value, previous, author, at (ISO 8601, UTC), ..."""
    return {"id": event.id, "run_id": event.run_id, "name": name, "field": event.field,
            "value": _json_value(event.value), "previous": _json_value(event.previous),
            "author": event.author, "at": _iso(event.at_ns), "at_ns": event.at_ns, "batch": event.batch_id,
            "undoes": event.undoes}


def label_history(store_root: Path, run: str | None = None) -> list[dict[str, object]]:
    """Label events of one run (or of every run), oldest first (``label history``)."""
    desk = open_desk(store_root, readonly=True)
    names = {r.run_id: r.name for r in desk.runs()}
    run_id = desk.resolve(run).run_id if run is not None else None
    return [event_record(e, names.get(e.run_id)) for e in desk.history(run_id)]


def undo_label(store_root: Path, run: str, *, author: str) -> ChangeReport:
    """Revert the latest change of a run that is not undone yet (``label undo``)."""
    desk = open_desk(store_root)
    info = desk.resolve(run)
    result = desk.undo(info.run_id, author=author)
    planned = tuple(PlannedChange(e.run_id, info.name, e.field, e.previous, e.value) for e in result.events)
    return ChangeReport(planned, result.events, False, 1)


def import_labels(store_root: Path, path: Path, *, author: str, config: Path | None = None,
                  dry_run: bool = False) -> ChangeReport:
    """Apply a label CSV (``label import``): every row is checked first; one bad row writes nothing."""
    desk = open_desk(store_root, config, readonly=dry_run)
    planned = plan_changes(desk, read_label_csv(path), str(path))
    return _write(desk, planned, author=author, source=f"cli import {Path(path).name}", dry_run=dry_run)


def export_labels(store_root: Path, fmt: ExportKind = "csv") -> tuple[str, int]:
    """The current labels of every run as CSV or JSON text, and the number of runs (``label export``)."""
    desk = open_desk(store_root, readonly=True)
    rows = label_rows(desk)
    if fmt == "json":
        return json.dumps(rows, indent=1) + "\n", len(rows)
    return write_label_csv(rows), len(rows)


def export_labels_to(store_root: Path, out: Path, fmt: ExportKind = "csv") -> int:
    """Write :func:`export_labels`'s text to ``out`` atomically (a reader sees the old file or the new
    one); the number of runs. A :class:`UsageError` when ``out`` cannot be written."""
    text, n = export_labels(store_root, fmt)
    try:
        write_text_atomic(out, text)
    except OSError as err:
        raise UsageError(f"cannot write {out} ({err.strerror})") from err
    return n


def _none_matched(pattern: NamePattern, names: Sequence[str]) -> str:
    """The one line of a from-names that matched nothing: how many runs, some names, what was expected."""
    if not names:
        return f"no runs in the store to label from names with pattern {pattern.pattern!r}; ingest bags first"
    shown = ", ".join(repr(n) for n in names[:3]) + (", ..." if len(names) > 3 else "")
    example = pattern.example()
    like = f"names like {example!r}" if example else "names matching it"
    return (f"no run name matches the pattern {pattern.pattern!r}: looked at {len(names)} run(s) ({shown}); "
            f"it expects {like}, the pattern starting at a word; nothing was written")


def labels_from_names(store_root: Path, pattern: str, *, author: str, config: Path | None = None,
                      dry_run: bool = False, overwrite: bool = False) -> NamesReport:
    """Labels parsed out of the runs' source file names (``label from-names``).

    Fields already set are kept unless ``overwrite``. A parsed value the vocabulary does not admit
    is an error for the whole batch (nothing is written), and so is a pattern that matches no run's
    name (a :class:`LabelInputError` saying how many runs were looked at and what names it expects).
    """
    compiled = NamePattern.compile(pattern)
    desk = open_desk(store_root, config, readonly=dry_run)
    labels = desk.labels()
    planned: list[PlannedChange] = []
    unmatched: list[str] = []
    errors: list[str] = []
    matched = 0
    for info in desk.runs():
        found = compiled.parse(info.stem)
        if found is None:
            unmatched.append(info.name)
            continue
        matched += 1
        current = labels.get(info.run_id, Label(info.run_id))
        for name, text in found.items():
            try:
                value = desk.vocabulary.check(name, text)
            except LabelInputError as err:
                errors.append(f"{info.name}: {err}")
                continue
            old = current.value(name)  # type: ignore[arg-type]
            if old != value and (overwrite or old is None):
                planned.append(PlannedChange(info.run_id, info.name, name, old, value))
    if not matched:
        raise LabelInputError(_none_matched(compiled, unmatched))
    if errors:
        more = f" (and {len(errors) - 3} more)" if len(errors) > 3 else ""
        raise LabelInputError("; ".join(errors[:3]) + more + "; nothing was written")
    report = _write(desk, planned, author=author, source=f"cli from-names {pattern}", dry_run=dry_run)
    return NamesReport(report, matched, tuple(unmatched))


def serve_labels(store_root: Path, *, host: str = "127.0.0.1", port: int = 8765, allow_remote: bool = False,
                 author: str | None = None, config: Path | None = None,
                 on_ready: Callable[[str], None] | None = None,
                 on_warning: Callable[[str], None] | None = None) -> None:
    """Serve the labelling page until interrupted (``label serve``).

    Binding anywhere but a loopback address needs ``allow_remote`` (the page has no login) and
    prints a warning.
    """
    if not is_loopback(host):
        if not allow_remote:
            raise UsageError(f"--host {host} would let other machines reach the labelling page, which has no "
                             "login; add --allow-remote if that is what you want")
        if on_warning is not None:
            on_warning(f"warning: serving on {host}: anyone who can reach this address can change the labels "
                       "of this store")
    if not 0 <= port <= 65535:
        raise UsageError(f"--port {port} is not a TCP port (0 to 65535; 0 picks a free one)")
    desk = open_desk(store_root, config)
    server = LabelServer(desk, author=author or f"{default_author()}@web", host=host, port=port)
    try:
        server.serve_forever(on_ready)
    except KeyboardInterrupt:
        return
