"""Label files: CSV of one row per run, written by ``label export`` and read by ``label import``.

Columns: ``run_id`` (or ``run``: an id, id prefix or source file name), then any of ``terrain``,
``rock``, ``outcome``, ``valid``, ``window_start_ns`` and ``window_end_ns`` (both or neither),
``note``. An empty cell leaves the field as it is, so importing an export changes nothing. The
informational columns of an export (``source``, ``labelled``, ``version``, ``updated_at_ns``,
``author``) are ignored; any other column is an error (a misspelt field would otherwise be lost).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from workbench.label.desk import LabelDesk
from workbench.label.vocabulary import LabelInputError
from workbench.store import Label, LabelChange, LabelValue

__all__ = ["EXPORT_COLUMNS", "PlannedChange", "label_rows", "plan_changes", "read_label_csv",
           "write_label_csv"]

EXPORT_COLUMNS: Final = ("run_id", "source", "terrain", "rock", "outcome", "valid", "window_start_ns",
                         "window_end_ns", "note", "labelled", "version", "updated_at_ns", "author")
_INFO_COLUMNS: Final = frozenset({"source", "labelled", "version", "updated_at_ns", "author"})
_FIELD_COLUMNS: Final = ("terrain", "rock", "outcome", "valid", "note")
_MAX_ERRORS_SHOWN: Final = 3


@dataclass(frozen=True, slots=True)
class PlannedChange:
    """One change an import or a batch would make: the run (id and file name), field, old and new value."""

    run_id: str
    name: str
    field: str
    old: LabelValue
    new: LabelValue

    def change(self) -> LabelChange:
        return LabelChange(self.run_id, self.field, self.new)  # type: ignore[arg-type]


def read_label_csv(path: Path) -> list[dict[str, str]]:
    """Rows of a label CSV as dicts of stripped text (header names lower-cased)."""
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise LabelInputError(f"label file {path} not found") from None
    except (OSError, UnicodeDecodeError) as err:
        raise LabelInputError(f"cannot read label file {path} ({err})") from err
    reader = csv.reader(io.StringIO(text))
    try:
        rows = list(reader)
    except csv.Error as err:
        raise LabelInputError(f"{path}: not a readable CSV file ({err})") from err
    if not rows:
        raise LabelInputError(f"{path} is empty; it needs a header row (run_id, terrain, rock, ...)")
    header = [h.strip().lower() for h in rows[0]]
    out = []
    for number, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise LabelInputError(f"{path} row {number}: {len(row)} cells, but the header has {len(header)}")
        out.append({"#row": str(number), **{h: cell.strip() for h, cell in zip(header, row, strict=True)}})
    return out


def plan_changes(desk: LabelDesk, rows: Sequence[Mapping[str, str]], where: str) -> list[PlannedChange]:
    """The changes ``rows`` (from :func:`read_label_csv`) make to the current labels.

    Every row is checked before anything is planned; all problems are reported together in one
    LabelInputError (first few shown), so an import is all or nothing. Cells equal to the current
    value plan nothing.
    """
    columns = set().union(*(r.keys() for r in rows)) - {"#row"} if rows else set()
    key = "run_id" if "run_id" in columns else "run" if "run" in columns else None
    if rows and key is None:
        raise LabelInputError(f"{where}: no run_id (or run) column; columns: {', '.join(sorted(columns))}")
    unknown = sorted(columns - {"run_id", "run", *_FIELD_COLUMNS, "window_start_ns", "window_end_ns",
                                *_INFO_COLUMNS})
    if unknown:
        raise LabelInputError(f"{where}: unknown column {unknown[0]!r} (label columns: run_id, "
                              f"{', '.join(_FIELD_COLUMNS)}, window_start_ns, window_end_ns)")
    errors: list[str] = []
    planned: list[PlannedChange] = []
    seen: dict[str, str] = {}
    labels = desk.labels()
    for row in rows:
        at = f"{where} row {row['#row']}"
        try:
            assert key is not None
            info = desk.resolve(row[key])
            if info.run_id in seen:
                raise LabelInputError(f"run {info.run_id[:12]} ({info.name}) is also in row "
                                      f"{seen[info.run_id]}")
            seen[info.run_id] = row["#row"]
            current = labels.get(info.run_id, Label(info.run_id))
            values: dict[str, LabelValue] = {}
            for name in _FIELD_COLUMNS:
                if row.get(name):
                    values[name] = desk.vocabulary.parse(name, row[name])
            start, end = row.get("window_start_ns", ""), row.get("window_end_ns", "")
            if start or end:
                if not (start and end):
                    raise LabelInputError("window_start_ns and window_end_ns go together; one is empty")
                values["window"] = desk.vocabulary.parse("window", f"{start} {end}")
            for name, value in values.items():
                old = current.value(name)  # type: ignore[arg-type]
                if old != value:
                    planned.append(PlannedChange(info.run_id, info.name, name, old, value))
        except LabelInputError as err:
            errors.append(f"{at}: {err}")
    if errors:
        more = f" (and {len(errors) - _MAX_ERRORS_SHOWN} more)" if len(errors) > _MAX_ERRORS_SHOWN else ""
        raise LabelInputError("; ".join(errors[:_MAX_ERRORS_SHOWN]) + more + "; nothing was written")
    return planned


def label_rows(desk: LabelDesk) -> list[dict[str, object]]:
    """One row per committed run with its current label (EXPORT_COLUMNS), by file name."""
    labels = desk.labels()
    rows: list[dict[str, object]] = []
    for info in desk.runs():
        lab = labels.get(info.run_id, Label(info.run_id))
        rows.append({
            "run_id": info.run_id, "source": info.name, "terrain": lab.terrain, "rock": lab.rock,
            "outcome": lab.outcome, "valid": lab.valid,
            "window_start_ns": None if lab.window is None else lab.window[0],
            "window_end_ns": None if lab.window is None else lab.window[1],
            "note": lab.note, "labelled": desk.is_labelled(lab), "version": lab.version,
            "updated_at_ns": lab.updated_at_ns or None, "author": lab.author or None,
        })
    return rows


def write_label_csv(rows: Iterable[Mapping[str, object]]) -> str:
    """CSV text of label rows (header EXPORT_COLUMNS; empty cells for unset values)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(EXPORT_COLUMNS)
    for row in rows:
        cells = []
        for col in EXPORT_COLUMNS:
            v = row.get(col)
            cells.append("" if v is None else ("true" if v is True else "false" if v is False else str(v)))
        writer.writerow(cells)
    return buf.getvalue()
