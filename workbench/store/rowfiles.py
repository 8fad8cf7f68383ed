"""Store-wide tables kept as one Parquet row file per key under one folder (``models``,
``evaluations``): what reading, ordering, checking and writing those rows have in common.

A row file is written atomically (under the caller's lock), so a reader sees a whole row or none;
the table is every row file of the folder, read with exactly the table's schema.
"""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

import pyarrow as pa
import pyarrow.parquet as pq

from workbench.core.errors import StoreError
from workbench.store import layout
from workbench.store.atomic import write_parquet_atomic
from workbench.store.schemas import TABLES, TableSchema

__all__ = ["RowFileTable"]


class RowFileTable:
    """Base of a table of row files: ``TABLE`` names it, ``ORDER`` is the column its rows are read
    newest first by, ``WHAT`` names a row in messages and ``REDO`` says how to make a bad one again."""

    TABLE: ClassVar[str]
    ORDER: ClassVar[str]
    WHAT: ClassVar[str]
    REDO: ClassVar[str]

    def __init__(self, root: Path, folder: Path, *, readonly: bool = False) -> None:
        self.root = root
        self.readonly = readonly
        self.folder = folder
        self.schema: TableSchema = TABLES[self.TABLE]

    def row_files(self) -> list[Path]:
        """The row files, sorted by name."""
        return sorted(self.folder.glob("*.parquet")) if self.folder.is_dir() else []

    def table(self) -> pa.Table:
        """Every row (exactly the table's schema), the newest by ``ORDER`` first (ties by file name)."""
        parts = [self.read_row(f) for f in self.row_files()]
        data = pa.concat_tables(parts) if parts else self.schema.empty()
        if data.num_rows > 1:
            first_key = self.schema.column_names[0]
            data = data.sort_by([(self.ORDER, "descending"), (first_key, "ascending")])
        return data

    def read_row(self, path: Path) -> pa.Table:
        """One row file, cast to the table's schema; a :class:`StoreError` saying how to redo it."""
        try:
            return pq.read_table(path).select(self.schema.column_names).cast(self.schema.schema)
        except (OSError, KeyError, ValueError, pa.ArrowException) as err:
            msg = f"cannot read the {self.WHAT} {path} ({err}); delete it and {self.REDO}"
            raise StoreError(msg) from err

    def unreadable(self) -> list[tuple[Path, str]]:
        """The row files that cannot be read, with why."""
        problems = []
        for row_file in self.row_files():
            try:
                self.read_row(row_file)
            except StoreError as err:
                problems.append((row_file, f"not a readable {self.TABLE} row ({err})"))
        return problems

    def writable_folder(self) -> None:
        """Refuse a read-only store; make the folder and the locks folder."""
        if self.readonly:
            raise StoreError(f"the store at {self.root} was opened read-only")
        try:
            self.folder.mkdir(exist_ok=True)
            layout.locks_dir(self.root).mkdir(exist_ok=True)
        except OSError as err:
            raise StoreError(f"cannot write the {self.TABLE} folder {self.folder} ({err.strerror})") from err

    def write_row(self, row_file: Path, table: pa.Table) -> None:
        """Write one row file atomically (hold the row's lock around it)."""
        try:
            write_parquet_atomic(row_file, table, compression="zstd")
        except OSError as err:
            raise StoreError(f"cannot write {row_file} ({err.strerror})") from err
