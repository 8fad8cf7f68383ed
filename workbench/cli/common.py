"""Pieces every command shares: the store option, exit codes, list arguments, table printing."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

from workbench.app.config import DEFAULT_STORE
from workbench.cli.cmdline import Option, echo

if TYPE_CHECKING:
    import pyarrow as pa

    from workbench.app.outcome import Outcome

__all__ = [
    "DEFAULT_STORE",
    "EXIT_DAMAGED",
    "EXIT_FAILURE",
    "EXIT_OK",
    "EXIT_USAGE",
    "ClusterOpt",
    "StoreOpt",
    "echo_err",
    "exit_status",
    "format_table",
    "split_list",
]

EXIT_OK, EXIT_FAILURE, EXIT_USAGE, EXIT_DAMAGED = 0, 1, 2, 3

_EXIT_BY_OUTCOME: Mapping[Outcome, int] = {"ok": EXIT_OK, "partial": EXIT_DAMAGED, "failed": EXIT_FAILURE}

ClusterOpt = Annotated[
    str | None,
    Option("--cluster", help="Run on a Dask cluster: tcp://HOST:PORT (a running 'dask scheduler') or "
           "local:N (N local worker processes) (default: the config file's cluster address, else "
           "this machine)."),
]

StoreOpt = Annotated[
    Path,
    Option("--store", envvar="WORKBENCH_STORE", help="Store folder (env WORKBENCH_STORE).",
           show_default=True),
]


def echo_err(text: str) -> None:
    """Print one line to standard error."""
    echo(text, err=True)


def exit_status(outcome: Outcome) -> int:
    """The exit status of a use case's outcome: ok 0, partial 3 (damaged input, skipped runs), failed 1."""
    return _EXIT_BY_OUTCOME[outcome]


def split_list(values: Sequence[str] | None) -> list[str]:
    """The items of a repeatable, comma-separated option (``--runs a,b --runs c``), empty ones dropped."""
    return [v for item in values or () for v in item.split(",") if v]


def format_table(table: pa.Table, fmt: str) -> str:
    """Render an Arrow table as ``table`` (aligned text), ``csv`` or ``json`` (one array of objects)."""
    rows = table.to_pylist()
    if fmt == "json":
        return json.dumps(rows, default=str)
    if fmt == "csv":
        import csv
        import io

        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(table.column_names)
        for row in rows:
            writer.writerow([cell(v) for v in row.values()])
        return buf.getvalue().rstrip("\n")
    cols = table.column_names
    cells = [[cell(v) for v in row.values()] for row in rows]
    widths = [max([len(c)] + [len(r[i]) for r in cells]) for i, c in enumerate(cols)]
    out = ["  ".join(c.ljust(w) for c, w in zip(cols, widths, strict=True))]
    out.append("  ".join("-" * w for w in widths))
    out += ["  ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)) for r in cells]
    out.append(f"({len(rows)} row{'s' if len(rows) != 1 else ''})")
    return "\n".join(out)


def cell(v: object) -> str:
    """One value as table/CSV text."""
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list):
        return "; ".join(map(str, v))
    return str(v)
