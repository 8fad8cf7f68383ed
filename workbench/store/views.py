"""DuckDB views over the committed Parquet files, one per table (empty typed views when no file yet),
the ``run_names`` view (each run's short id and bag name), and the read-only lockdown of a connection
that runs other people's SQL over them."""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Final

import pyarrow as pa

from workbench.core.errors import StoreError
from workbench.store import layout
from workbench.store.runs import SHORT_ID_LENGTH
from workbench.store.schemas import TABLES, TableSchema

if TYPE_CHECKING:
    import duckdb

__all__ = [
    "LABELS_VIEW",
    "RUN_NAMES_COLUMNS",
    "RUN_NAMES_VIEW",
    "QueryRefusedError",
    "check_read_only",
    "create_views",
    "duckdb_type",
    "lock_down",
    "register_labels",
    "sql_list",
    "sql_string",
]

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

RUN_NAMES_VIEW: Final = "run_names"
RUN_NAMES_COLUMNS: Final[tuple[tuple[str, str, str], ...]] = (
    ("run_id", "run_id", "the run's id (a content hash)"),
    ("short_id", f"left(run_id, {SHORT_ID_LENGTH})", f"its first {SHORT_ID_LENGTH} characters, as "
                                                     "'workbench runs' shows it"),
    ("name", r"regexp_extract(rtrim(source_path, '/\'), '[^/\\]*$')",
     "the bag name: the file or folder name of source_path (see workbench.store.runs.bag_name)"),
    ("source_path", "source_path", "absolute path of the input as given at ingest"),
)
"""The ``run_names`` view over ``runs``: (column, SQL expression, description). It is computed when
queried, so the tables, their views and their files do not change; join it on ``run_id``."""


def duckdb_type(kind: pa.DataType) -> str:
    """DuckDB SQL type of an Arrow type used in the store's schemas."""
    if pa.types.is_list(kind):
        return duckdb_type(kind.value_type) + "[]"
    try:
        return _SIMPLE[kind]
    except KeyError:
        raise StoreError(f"no DuckDB type for Arrow type {kind}") from None


def sql_string(text: str) -> str:
    """``text`` as a SQL string literal: the one way a value (a run id, a config hash, a path) is put
    into the store's SQL."""
    return "'" + text.replace("'", "''") + "'"


def sql_list(values: Iterable[str]) -> str:
    """``values`` as the inside of a SQL ``IN (...)`` list of string literals (``NULL`` when empty,
    so that ``x IN (NULL)`` matches nothing)."""
    return ", ".join(sql_string(v) for v in values) or "NULL"


def _ident(name: str) -> str:
    return '"' + name.replace('"', '""') + '"'


def _empty_select(table: TableSchema) -> str:
    cols = ", ".join(f"CAST(NULL AS {duckdb_type(c.type)}) AS {_ident(c.name)}" for c in table.columns)
    return f"SELECT {cols} WHERE false"


def _source(root: Path, table: TableSchema) -> str | None:
    pattern = (layout.store_table_glob(root, table.name) if table.scope == "store"
               else layout.table_glob(root, table.name, features=table.scope == "features"))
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
    One more view, ``run_names`` (:data:`RUN_NAMES_COLUMNS`), gives each run's short id and bag name.
    """
    for table in TABLES.values():
        source = _source(root, table)
        if source is None:
            select = _empty_select(table)
        else:
            cols = ", ".join(_ident(c) for c in table.column_names)
            select = f"SELECT {cols} FROM read_parquet({source}, union_by_name = true)"
            if table.added_columns:  # units of an older table version lack them: null there
                select = (f"SELECT {cols} FROM (SELECT * FROM read_parquet({source}, union_by_name = true) "
                          f"UNION ALL BY NAME {_empty_select(table)})")
        con.execute(f"CREATE OR REPLACE VIEW {_ident(table.name)} AS {select}")
    names = ", ".join(f"{expr} AS {_ident(name)}" for name, expr, _ in RUN_NAMES_COLUMNS)
    con.execute(f"CREATE OR REPLACE VIEW {_ident(RUN_NAMES_VIEW)} AS SELECT {names} FROM runs")


def register_labels(con: duckdb.DuckDBPyConnection, labels: pa.Table) -> None:
    """Make the current labels (an Arrow table, see :mod:`workbench.store.labels`) the ``labels`` view.

    DuckDB cannot read SQLite here without downloading an extension, so the labels are materialised
    once per connection: the view is a snapshot taken when the connection opens.
    """
    con.register(LABELS_VIEW, labels)


class QueryRefusedError(StoreError):
    """A read-only query asked to write, attach, install or reach outside the store (a usage error)."""

    exit_code = 2


# DESCRIBE, SHOW, SUMMARIZE, VALUES, WITH, FROM-first queries and PIVOT ... IN (...) parse as SELECT
_READ_PRAGMAS = frozenset({
    "collations", "database_list", "database_size", "functions", "platform", "show", "show_databases",
    "show_tables", "show_tables_expanded", "storage_info", "table_info", "user_agent", "version",
})
_LEAD = r"(?:\s+|--[^\n]*(?:\n|$)|/\*.*?\*/)*"  # whitespace and comments before a keyword
_EXPLAIN = re.compile(_LEAD + r"EXPLAIN\b\s*(?:ANALY[SZ]E\b|\([^()]*\))?", re.IGNORECASE | re.DOTALL)
_PRAGMA = re.compile(_LEAD + r"PRAGMA\s+([A-Za-z_][A-Za-z0-9_]*)", re.IGNORECASE | re.DOTALL)
_WHAT = {
    "COPY": "COPY writes or reads files",
    "COPY_DATABASE": "COPY FROM DATABASE writes a database",
    "EXPORT": "EXPORT DATABASE writes files",
    "ATTACH": "ATTACH opens a database file",
    "DETACH": "DETACH changes the attached databases",
    "LOAD": "INSTALL and LOAD add extensions",
    "EXTENSION": "extension statements add code",
    "SET": "SET and USE change settings",
    "VARIABLE_SET": "SET VARIABLE changes state",
}
_REFUSED_HINT = ("the store is queried read-only (SELECT, WITH, EXPLAIN, DESCRIBE, SHOW, SUMMARIZE and "
                 "PRAGMA table_info are allowed); pass --allow-write to run any DuckDB statement (it can "
                 "overwrite the store's files)")


def _first_line(text: str) -> str:
    flat = " ".join(text.split())
    return flat if len(flat) <= 80 else flat[:77] + "..."


def _check_statement(con: duckdb.DuckDBPyConnection, text: str, depth: int = 0) -> None:
    import duckdb

    try:
        statements = con.extract_statements(text)
    except duckdb.Error as err:  # the caller runs it and reports DuckDB's own parse error
        if depth == 0:
            return
        raise QueryRefusedError(f"cannot check {_first_line(text)!r} ({str(err).splitlines()[0]}); "
                                f"{_REFUSED_HINT}") from err
    for statement in statements:
        kind = statement.type.name
        sql = statement.query
        if kind == "SELECT":
            continue
        if kind == "EXPLAIN" and depth < 4 and (m := _EXPLAIN.match(sql)) and sql[m.end():].strip():
            _check_statement(con, sql[m.end():], depth + 1)  # EXPLAIN ANALYZE runs its statement
            continue
        if kind == "PRAGMA" and (m := _PRAGMA.match(sql)) and m.group(1).lower() in _READ_PRAGMAS:
            continue
        what = _WHAT.get(kind, f"{kind.replace('_', ' ')} statements change state")
        raise QueryRefusedError(f"refused {_first_line(sql)!r} ({what}): {_REFUSED_HINT}")


def check_read_only(con: duckdb.DuckDBPyConnection, sql: str) -> None:
    """Raise :class:`QueryRefusedError` unless every statement of ``sql`` only reads.

    Allowed: SELECT (with WITH, VALUES, DESCRIBE, SHOW, SUMMARIZE, which DuckDB parses as SELECT),
    EXPLAIN [ANALYZE] of an allowed statement, and the PRAGMAs that list the catalog. Everything
    else (COPY, EXPORT, ATTACH, INSTALL, LOAD, SET, CREATE, INSERT, UPDATE, DELETE, DROP, ...) is
    refused. SQL that does not parse passes: running it gives DuckDB's parse error.
    """
    _check_statement(con, sql)


def _readable_dirs(root: Path) -> list[Path]:
    """The folders a read-only connection may read: those holding the committed table files."""
    return [layout.runs_dir(root), layout.features_dir(root), layout.models_dir(root),
            layout.evaluations_dir(root)]


def lock_down(con: duckdb.DuckDBPyConnection, root: Path) -> None:
    """Confine ``con`` to reading the store under ``root``, for good.

    After :func:`create_views`: files can be read only under the store's ``runs/``, ``features/`` and
    ``models/`` folders (``allowed_directories``), no other file, URL or database can be opened and no
    extension installed or loaded (``enable_external_access = false``, no auto-install or auto-load), and the
    configuration is locked (``lock_configuration``) so no statement can undo it. It does not stop a
    ``COPY ... TO`` into those folders: :func:`check_read_only` refuses writing statements.
    """
    allowed = ", ".join(sql_string(str(d) + "/") for d in _readable_dirs(root))
    for setting in (f"SET allowed_directories = [{allowed}]",
                    "SET autoinstall_known_extensions = false",
                    "SET autoload_known_extensions = false",
                    "SET allow_persistent_secrets = false",
                    "SET enable_external_access = false",
                    "SET lock_configuration = true"):
        con.execute(setting)
