"""The report context: plain data (numbers and small tables) built once, rendered to HTML and PDF.

The app queries the store and the section functions compute the sections of a :class:`ReportContext`
from the tables it hands them; the renderers never see the store, so the HTML, the PDF, the figure
files and the CSV files all show the same numbers.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Final

from workbench.core.errors import ReportError

__all__ = ["SECTION_TITLES", "Cell", "DataTable", "ReportContext", "Section", "format_number"]

Cell = str | int | float | bool | None
"""One value of a :class:`DataTable`."""

SECTION_TITLES: Final[Mapping[str, str]] = {
    "campaign": "Campaign summary",
    "force": "Force by terrain and rock",
    "dependency": "Dependency graph",
    "slope": "Surface slope estimation by terrain",
    "volume": "Volume estimation by rock",
    "traces": "Force traces",
    "quality": "Model quality",
    "generalisation": "Generalisation",
    "vpp": "VPP classes",
    "claims": "The study’s claims, tested",
    "replay": "Replay",
}
"""Section keys in report order and their headings."""


def format_number(value: object, digits: int = 3) -> str:
    """``value`` as a reader wants it in a sentence: ``digits`` significant digits (-16.369393 ->
    ``-16.4``), whole numbers from ``10**(digits - 1)`` up (1784.3 -> ``1784``), ints as they are,
    ``n/a`` for None, NaN and infinities; anything else as ``str``."""
    if value is None:
        return "n/a"
    if isinstance(value, bool) or not isinstance(value, int | float):
        return str(value)
    if isinstance(value, int):
        return str(value)
    if not math.isfinite(value):
        return "n/a"
    if value == 0:
        return "0"
    if abs(value) >= 10 ** (digits - 1):
        return f"{value:.0f}"
    return f"{value:.{digits}g}"


@dataclass(frozen=True)
class DataTable:
    """A named table: column names and rows of plain values (the numbers behind a figure)."""

    name: str
    columns: tuple[str, ...]
    rows: tuple[tuple[Cell, ...], ...]

    def __post_init__(self) -> None:
        for row in self.rows:
            if len(row) != len(self.columns):
                raise ReportError(
                    f"table {self.name!r}: a row has {len(row)} values for {len(self.columns)} columns"
                )

    @classmethod
    def from_records(
        cls, name: str, columns: Sequence[str], records: Sequence[Mapping[str, Cell]]
    ) -> DataTable:
        """A table from dicts (missing keys become None)."""
        return cls(name, tuple(columns), tuple(tuple(r.get(c) for c in columns) for r in records))

    @property
    def n_rows(self) -> int:
        return len(self.rows)

    def column(self, name: str) -> list[Cell]:
        """The values of column ``name``."""
        try:
            j = self.columns.index(name)
        except ValueError:
            raise ReportError(
                f"table {self.name!r} has no column {name!r} (columns: {', '.join(self.columns)})"
            ) from None
        return [row[j] for row in self.rows]

    def floats(self, name: str) -> list[float]:
        """Column ``name`` as floats (None becomes NaN)."""
        return [math.nan if v is None else float(v) for v in self.column(name)]

    def records(self) -> list[dict[str, Cell]]:
        """The rows as dicts."""
        return [dict(zip(self.columns, row, strict=True)) for row in self.rows]

    def to_csv(self) -> str:
        """CSV text: a header line, then one line per row; floats with full precision (``repr``),
        None and NaN as empty cells."""
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(self.columns)
        for row in self.rows:
            writer.writerow([_csv_cell(v) for v in row])
        return buf.getvalue()


def _csv_cell(v: Cell) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


@dataclass(frozen=True)
class Section:
    """One numbered section: its heading, a caption saying what was computed from how many runs and
    frames, the tables behind its figures, and ``missing``: why it has no data (None when it has)."""

    key: str
    caption: str
    tables: tuple[DataTable, ...] = ()
    missing: str | None = None
    notes: tuple[str, ...] = ()
    facts: Mapping[str, Cell] = field(default_factory=dict)

    @property
    def title(self) -> str:
        return SECTION_TITLES[self.key]

    @property
    def number(self) -> int:
        return list(SECTION_TITLES).index(self.key) + 1

    def table(self, name: str) -> DataTable:
        """The table called ``name``."""
        for t in self.tables:
            if t.name == name:
                return t
        raise ReportError(f"section {self.key!r} has no table {name!r}")


@dataclass(frozen=True)
class ReportContext:
    """Everything a report shows: the store it describes, the run selection, totals, sections (in
    :data:`SECTION_TITLES` order) and ``skipped``: the selected runs a stage left out because it
    failed on them, as ``(run_id, stage, reason)``, shown in a note at the top."""

    title: str
    store_name: str
    selection: str
    n_runs: int
    n_frames: int
    generated: str
    delta_n: float
    sections: tuple[Section, ...]
    provenance: Mapping[str, str] = field(default_factory=dict)
    skipped: tuple[tuple[str, str, str], ...] = ()

    def __post_init__(self) -> None:
        keys = [s.key for s in self.sections]
        unknown = [k for k in keys if k not in SECTION_TITLES]
        if unknown:
            raise ReportError(
                f"unknown report section {unknown[0]!r} (sections: {', '.join(SECTION_TITLES)})"
            )
        if len(set(keys)) != len(keys):
            raise ReportError("a report section appears twice")

    def skipped_table(self) -> DataTable:
        """The skipped runs as a table (``run_id``, ``stage``, ``reason``)."""
        return DataTable("skipped_runs", ("run_id", "stage", "reason"), self.skipped)

    def section(self, key: str) -> Section:
        """The section called ``key``."""
        for s in self.sections:
            if s.key == key:
                return s
        raise ReportError(f"the report has no section {key!r}")
