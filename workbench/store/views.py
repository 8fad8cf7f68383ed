"""DuckDB views over the committed Parquet files, one per table (empty typed views when no file yet)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import pyarrow as pa

from workbench.core.errors import StoreError
from workbench.store import layout
from workbench.store.schemas import TABLES, TableSchema

if TYPE_CHECKING:
    import duckdb

__all__ = ["LABELS_VIEW", "create_views", "duckdb_type", "register_labels", "sql_string"]

_SIMPLE = {
    pa.string(): "VARCHAR",
    pa.bool_(): "BOOLEAN",
    pa.int8(): "TINYINT",
    pa.int16(): "SMALLINT",
    pa.int32(): "INTEGER",
    pa.int64(): "BIGINT",
    pa.float32(): "FLOAT",
    pa.float64(): "DOUBLE",
}
_GLOB_CHARS = frozenset("*?[]{}")
LABELS_VIEW = "labels"


def duckdb_type(kind: pa.DataType) -> str:
    """DuckDB SQL type of an Arrow type used in the store's schemas."""
    if pa.types.is_list(kind):
        return duckdb_type(kind.value_type) + "[]"
    try:
        return _SIMPLE[kind]
    except KeyError:
        raise StoreError(f"no DuckDB type for Arrow type {kind}") from None


def sql_string(text: str) -> str:
    """``text`` as a SQL string literal."""
    return "'" + text.replace("'", "''") + "'"


def _ident(name: str) -> str:
    return '"' + name.replace('"', '""') + '"'


def _empty_select(table: TableSchema) -> str:
    cols = ", ".join(f"CAST(NULL AS {duckdb_type(c.type)}) AS {_ident(c.name)}" for c in table.columns)
    return f"SELECT {cols} WHERE false"


def _source(root: Path, table: TableSchema) -> str | None:
    pattern = layout.table_glob(root, table.name, features=table.scope == "features")
    rel = Path(pattern).relative_to(root)
    files = sorted(root.glob(str(rel)))
    if not files:
        return None
    if _GLOB_CHARS.isdisjoint(str(root)):
        return sql_string(pattern)
    # the root itself contains glob characters: list the files instead (a snapshot)
    return "[" + ", ".join(sql_string(str(f)) for f in files) + "]"


def create_views(con: duckdb.DuckDBPyConnection, root: Path) -> None:
    """Create one view per table in ``con`` over the committed files under ``root``.

    A table with files reads them with ``read_parquet(<glob>, union_by_name = true)`` (the glob is
    expanded at each query); a table without files is an empty view with the schema's columns and
    types. Features tables read all config hashes (the ``config_hash`` column tells them apart).
    """
    for table in TABLES.values():
        source = _source(root, table)
        if source is None:
            select = _empty_select(table)
        else:
            cols = ", ".join(_ident(c) for c in table.column_names)
            select = f"SELECT {cols} FROM read_parquet({source}, union_by_name = true)"
        con.execute(f"CREATE OR REPLACE VIEW {_ident(table.name)} AS {select}")


def register_labels(con: duckdb.DuckDBPyConnection, labels: pa.Table) -> None:
    """Make the current labels (an Arrow table, see :mod:`workbench.store.labels`) the ``labels`` view.

    DuckDB cannot read SQLite here without downloading an extension, so the labels are materialised
    once per connection: the view is a snapshot taken when the connection opens.
    """
    con.register(LABELS_VIEW, labels)
