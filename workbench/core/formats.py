"""The format of a file a command writes: from ``--format`` when given, else from the file's suffix.

One map (:data:`SUFFIX_FORMATS`) and one function (:func:`format_for`) for every command that writes a
table to a file (``dataset --out``, ``export --out``, ``label export --out``)::

    format_for(Path("data.csv"))                  # 'csv'
    format_for(Path("data.csv"), "parquet")       # 'parquet': --format wins
    format_for(Path("data.txt"))                  # UsageError: cannot tell the format of data.txt ...

JSON is one JSON array of row objects; JSON lines (``.jsonl``, ``.ndjson``) is not written (no writer
of the store, the dataset or the labels makes it), so those suffixes are unknown ones.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Final

from workbench.core.errors import UsageError

__all__ = ["FILE_FORMATS", "SUFFIX_FORMATS", "format_for", "suffix_help"]

FILE_FORMATS: Final[tuple[str, ...]] = ("parquet", "csv", "json")
"""Formats a table can be written in, in the order help texts name them."""

SUFFIX_FORMATS: Final[Mapping[str, str]] = {".parquet": "parquet", ".pq": "parquet", ".csv": "csv",
                                            ".json": "json"}
"""File suffix (lower case) -> the format a file with it is written in."""


def suffix_help(formats: Sequence[str] = FILE_FORMATS) -> str:
    """The suffixes of ``formats`` for a help or error text: ``.parquet/.pq parquet, .csv csv``."""
    return ", ".join("/".join(s for s, f in SUFFIX_FORMATS.items() if f == fmt) + f" {fmt}"
                     for fmt in formats if fmt in SUFFIX_FORMATS.values())


def format_for(path: Path, fmt: str | None = None, *, formats: Sequence[str] = FILE_FORMATS) -> str:
    """The format to write ``path`` in: ``fmt`` when given (one of ``formats``), else the one its suffix
    names (:data:`SUFFIX_FORMATS`, case ignored).

    A :class:`UsageError` (one line naming the file; exit status 2) when ``fmt`` is not one of
    ``formats``, the suffix is unknown, or it names a format not in ``formats``."""
    if fmt is not None:
        if fmt not in formats:
            raise UsageError(f"unknown format {fmt!r} for {path}; choose one of {', '.join(formats)}")
        return fmt
    path = Path(path)
    suffix = path.suffix.lower()
    found = SUFFIX_FORMATS.get(suffix)
    said = f"its suffix {suffix!r}" if suffix else "a name without a suffix"
    if found is None:
        raise UsageError(f"cannot tell the format of {path} from {said} (known suffixes: "
                         f"{suffix_help(formats)}); name the file so, or pass --format "
                         f"{'|'.join(formats)}")
    if found not in formats:
        raise UsageError(f"{path}: its suffix {suffix!r} means {found}, which this command does not write "
                         f"(known suffixes: {suffix_help(formats)}); rename the file or pass --format "
                         f"{'|'.join(formats)}")
    return found
