"""Writing one unit (a run, or a run's features under one config) with an atomic commit.

Rows are streamed to one Parquet file per table in ``staging/<stem>/`` and buffered only up to a row
group, so memory stays bounded whatever the size of the input. Row groups are encoded and written by
a helper thread (Arrow releases the GIL meanwhile), one at a time, so the caller goes on producing
rows on the other core. :meth:`RunWriter.commit` makes the unit visible in one rename; until then
(and after an abort, a crash or a SIGKILL) nothing of it is.

A run can also be written by parts (a large bag cut into chunk ranges, each read by its own task,
possibly in another process or on another machine of a shared store): the writer of the run, held
by the coordinating process with the run's lock, hands each task a directory inside its own staging
directory (:meth:`RunWriter.part_dir`); the task writes its rows there with a :class:`PartWriter`;
:meth:`RunWriter.append_part` then streams each part's rows into the run, in part order, and the
commit removes the parts before it publishes. A kill before the commit leaves only staging, which
the next writer of the run (or the sweep of the next writable open) removes: never a half run, and a
re-run starts clean. A part written twice (a task retried after its worker died) starts over.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Final

import pyarrow as pa
import pyarrow.parquet as pq

from workbench.core.errors import StoreError
from workbench.store import layout
from workbench.store.atomic import exchange_dirs, fsync_dir, fsync_file, remove_tree
from workbench.store.batch import TableData, to_table
from workbench.store.lock import FileLock
from workbench.store.schemas import STORE_SCHEMA_VERSION, TABLES, Scope, TableSchema, tables_in_scope

__all__ = ["ROW_GROUP_BYTES", "ROW_GROUP_ROWS", "PartWriter", "RunWriter", "recover_unit"]

ROW_GROUP_ROWS: Final = 262_144
"""Rows buffered per table before a row group is written (also the largest row group)."""
ROW_GROUP_BYTES: Final = 32 * 1024 * 1024
"""Bytes buffered per table before a row group is written, whatever the row count."""

MANIFEST_FORMAT: Final = "workbench-run"


class _Background:
    """The helper thread that encodes and writes row groups, started on first use."""

    def __init__(self) -> None:
        self._pool: ThreadPoolExecutor | None = None

    def submit(self, writer: pq.ParquetWriter, data: pa.Table) -> Future[None]:
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="workbench-parquet")
        return self._pool.submit(writer.write_table, data, row_group_size=ROW_GROUP_ROWS)

    def shutdown(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None


@dataclass
class _TableSink:
    schema: TableSchema
    path: Path
    background: _Background
    writer: pq.ParquetWriter | None = None
    pending: list[pa.Table] = field(default_factory=list)
    pending_rows: int = 0
    pending_bytes: int = 0
    rows: int = 0
    writing: Future[None] | None = None

    def add(self, data: pa.Table) -> None:
        self.pending.append(data)
        self.pending_rows += data.num_rows
        self.pending_bytes += data.nbytes
        self.rows += data.num_rows
        if self.pending_rows >= ROW_GROUP_ROWS or self.pending_bytes >= ROW_GROUP_BYTES:
            self.flush()

    def _open(self) -> pq.ParquetWriter:
        if self.writer is None:
            self.writer = pq.ParquetWriter(
                self.path, self.schema.schema, compression=self.schema.compression,
                use_dictionary=list(self.schema.dictionary), write_statistics=True,
            )
        return self.writer

    def _wait(self) -> None:
        """Wait for the row groups in flight; raises what writing them raised (OSError: disk full)."""
        if self.writing is not None:
            writing, self.writing = self.writing, None
            writing.result()

    def flush(self) -> None:
        """Hand the pending rows to the helper thread (after the previous batch of this table is on disk:
        that keeps the row order and at most two batches in memory)."""
        writer = self._open()
        if self.pending:
            data = pa.concat_tables(self.pending) if len(self.pending) > 1 else self.pending[0]
            self.pending, self.pending_rows, self.pending_bytes = [], 0, 0
            self._wait()
            self.writing = self.background.submit(writer, data)

    def close(self) -> None:
        self.flush()
        self._wait()
        if self.writer is not None:
            self.writer.close()
            self.writer = None

    def discard(self) -> None:
        self.pending = []
        with contextlib.suppress(OSError, pa.ArrowException):
            self._wait()
        if self.writer is not None:
            with contextlib.suppress(OSError, pa.ArrowException):
                self.writer.close()  # the staging directory is removed next
            self.writer = None


def _parse_stem(stem: str) -> tuple[str, str | None]:
    run_id, _, key = stem.partition("@")
    return run_id, (key or None)


def recover_unit(root: Path, stem: str) -> None:
    """Clean up after a dead writer of ``stem``; the caller holds the unit's lock.

    A replace that died between its two renames left the old unit in ``staging/<stem>.old`` and no
    unit in place: the old one is put back. Everything else in staging for ``stem`` is removed.
    """
    run_id, key = _parse_stem(stem)
    old = layout.staging_path(root, stem, "old")
    if old.is_dir():
        target = layout.unit_dir(root, run_id, key)
        if not target.exists() and layout.manifest_path(old).is_file():
            target.parent.mkdir(parents=True, exist_ok=True)
            old.rename(target)
            fsync_dir(target.parent)
        else:
            remove_tree(old)
    remove_tree(layout.staging_path(root, stem, "deleted"))
    remove_tree(layout.staging_path(root, stem))


class RunWriter:
    """Writes one unit: a run (``scope_key=None``) or a run's features under one config hash.

    Made by :meth:`workbench.store.Store.begin_run`, which blocks until it holds the unit's lock. Use
    it as a context manager: leaving the ``with`` block without :meth:`commit` (by an exception or
    not) aborts, so nothing half-written is ever visible::

        with store.begin_run(run_id) as writer:
            if writer.already_committed:
                return                      # another process (or an earlier ingest) wrote it
            writer.append("wrench", {"stamp_ns": stamps, ...})
            writer.set_provenance(config=cfg, inputs=[...])
            writer.commit()

    ``already_committed`` is True when the unit was committed when the lock was taken and ``force``
    was not asked: the writer then refuses appends (abort or leave the block). With ``force``,
    ``replaces`` says whether a committed unit will be replaced; the commit swaps it atomically
    (readers see the old or the new unit, never a partial one).
    """

    def __init__(self, root: Path, run_id: str, *, scope_key: str | None = None, force: bool = False) -> None:
        self.root = root
        self.run_id = run_id
        self.scope_key = scope_key
        self.scope: Scope = "run" if scope_key is None else "features"
        self.stem = layout.stem_of(run_id, scope_key)
        self.path = layout.unit_dir(root, run_id, scope_key)
        self.force = force
        self._staging = layout.staging_path(root, self.stem)
        self._sinks: dict[str, _TableSink] = {}
        self._background = _Background()
        self._provenance: dict[str, object] = {}
        self._closed = False
        self.committed = False
        self._lock = FileLock(layout.lock_path(root, self.stem))
        self._lock.acquire()
        try:
            recover_unit(root, self.stem)
            exists = self.path.is_dir()
            self.already_committed = exists and not force
            self.replaces = exists and force
            if not self.already_committed:
                self._staging.mkdir(parents=True)
        except BaseException:
            self._lock.release()
            raise

    # -- writing ---------------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise StoreError(f"writer for {self._what()} is closed (already committed or aborted)")
        if self.already_committed:
            raise StoreError(f"{self._what()} is already committed in {self.root}; pass force=True "
                             "(--force) to replace it")

    def _what(self) -> str:
        if self.scope_key is None:
            return f"run {self.run_id!r}"
        return f"features of run {self.run_id!r} under config {self.scope_key!r}"

    def _schema(self, table: str) -> TableSchema:
        schema = TABLES.get(table)
        if schema is None:
            raise StoreError(f"unknown table {table!r} (tables: {', '.join(TABLES)})")
        if schema.scope != self.scope:
            hint = ("begin_run(run_id, scope_key=<config hash>)" if schema.scope == "features"
                    else f"store.{schema.name}" if schema.scope == "store"
                    else "begin_run(run_id) without scope_key")
            raise StoreError(f"table {table!r} has scope {schema.scope!r}, but this writer writes "
                             f"{self._what()}; write it with {hint}")
        return schema

    def append(self, table: str, columns: TableData) -> None:
        """Validate one batch of rows of ``table`` and stream it to the staging file.

        ``columns`` maps column name to a 1-D numpy array, a sequence or an Arrow array (or a scalar,
        repeated), or is a pyarrow Table or RecordBatch. ``run_id`` (and in features tables
        ``config_hash``) may be left out: they are filled in. Raises :class:`StoreError` naming the
        table and column for an unknown or missing column, unequal lengths or values that do not fit.
        """
        self._check_open()
        schema = self._schema(table)
        fill: dict[str, object] = {"run_id": self.run_id}
        if self.scope_key is not None and "config_hash" in schema.column_names:
            fill["config_hash"] = self.scope_key
        data = to_table(schema, columns, fill=fill)
        sink = self._sinks.get(table)
        if sink is None:
            sink = _TableSink(schema, layout.table_file(self._staging, table), self._background)
            self._sinks[table] = sink
        try:
            sink.add(data)
        except OSError as err:
            raise StoreError(f"cannot write {sink.path} ({err.strerror}); is the disk full?") from err

    def set_provenance(self, **info: object) -> None:
        """Record JSON-serialisable provenance (config, versions, input hashes) in the manifest."""
        self._check_open()
        for key, value in info.items():
            try:
                json.dumps(value)
            except (TypeError, ValueError) as err:
                raise StoreError(f"provenance {key!r} of {self._what()} is not JSON-serialisable "
                                 f"({err})") from err
        self._provenance.update(info)

    @property
    def rows(self) -> dict[str, int]:
        """Rows appended so far, per table."""
        return {name: sink.rows for name, sink in self._sinks.items()}

    def part_dir(self, index: int) -> Path:
        """Where part ``index`` of this run is written (:class:`PartWriter`); inside the run's staging
        directory, so it lives under the run's lock and goes with it."""
        self._check_open()
        return layout.part_path(self._staging, index)

    def append_part(self, directory: Path, shift: dict[str, int] | None = None,
                    tables: Sequence[str] | None = None) -> None:
        """Stream the rows a :class:`PartWriter` left in ``directory`` into this unit, table by table
        in file order (only ``tables``, when given), adding ``shift[column]`` to that integer column
        where a table has it (the frame index of a later part starts where the earlier parts' frames
        end)."""
        self._check_open()
        for path in sorted(directory.glob("*.parquet")):
            if tables is not None and path.stem not in tables:
                continue
            try:
                source = pq.ParquetFile(path)
                for group in range(source.num_row_groups):
                    data = source.read_row_group(group)
                    data = data.drop_columns([c for c in ("run_id",) if c in data.column_names])
                    for column, by in (shift or {}).items():
                        if by and column in data.column_names:
                            where = data.column_names.index(column)
                            step = pa.scalar(by, data.schema.field(column).type)
                            import pyarrow.compute as pc  # 0.1 s on import: only a split run needs it

                            data = data.set_column(where, column, pc.add(data[column], step))
                    self.append(path.stem, data)
            except (OSError, pa.ArrowException) as err:
                raise StoreError(f"cannot read the part file {path} of {self._what()} ({err})") from err

    # -- commit / abort --------------------------------------------------------------------------

    def commit(self) -> None:
        """Close the files (empty ones for run tables never appended), write the manifest, publish.

        After it returns the unit is durable (fsynced) and visible; the lock is released.
        """
        self._check_open()
        try:
            remove_tree(layout.parts_path(self._staging))
            tables = self._finish_files()
            manifest = {
                "format": MANIFEST_FORMAT,
                "run_id": self.run_id,
                "scope": self.scope,
                "scope_key": self.scope_key,
                "schema_version": STORE_SCHEMA_VERSION,
                "committed_ns": time.time_ns(),
                "tables": tables,
                "provenance": self._provenance,
            }
            mpath = layout.manifest_path(self._staging)
            with mpath.open("w", encoding="utf-8") as fh:
                json.dump(manifest, fh, indent=2, sort_keys=True)
                fh.write("\n")
                fh.flush()
                os.fsync(fh.fileno())
            fsync_dir(self._staging)
            self._publish()
        except BaseException as err:
            self.abort()
            if isinstance(err, OSError):
                raise StoreError(f"cannot commit {self._what()} in {self.root} ({err.strerror}: "
                                 f"{err.filename})") from err
            raise
        self.committed = True
        self._close()

    def _finish_files(self) -> dict[str, dict[str, object]]:
        # A run gets every run table (empty ones too); a features unit holds only what its producer
        # wrote (obstacles, push events, predictions and replays each have their own config keys).
        tables: dict[str, dict[str, object]] = {}
        schemas = (tables_in_scope(self.scope) if self.scope == "run"
                   else [TABLES[name] for name in sorted(self._sinks)])
        sinks = []
        for schema in schemas:
            sink = self._sinks.get(schema.name)
            if sink is None:
                sink = _TableSink(schema, layout.table_file(self._staging, schema.name), self._background)
                self._sinks[schema.name] = sink
            sink.flush()  # every table's last rows are queued before the first file is closed
            sinks.append(sink)
        for schema, sink in zip(schemas, sinks, strict=True):
            sink.close()
            fsync_file(sink.path)
            tables[schema.name] = {"file": sink.path.name, "rows": sink.rows, "table_version": schema.version}
        return tables

    def _publish(self) -> None:
        parent = self.path.parent
        if not parent.is_dir():
            parent.mkdir(parents=True, exist_ok=True)
            fsync_dir(parent.parent)
        if not self.path.exists():
            self._staging.rename(self.path)
            fsync_dir(parent)
            return
        if not self.force:
            raise StoreError(f"{self._what()} appeared while it was being written; pass force=True to "
                             "replace it")
        if exchange_dirs(self._staging, self.path):
            # self._staging now holds the old unit; _close removes it
            fsync_dir(parent)
            return
        old = layout.staging_path(self.root, self.stem, "old")
        self.path.rename(old)
        try:
            self._staging.rename(self.path)
        except BaseException:
            old.rename(self.path)
            raise
        fsync_dir(parent)
        remove_tree(old)

    def abort(self) -> None:
        """Drop everything written so far and release the lock (no-op after commit or abort)."""
        if self._closed:
            return
        for sink in self._sinks.values():
            sink.discard()
        self._close()

    def _close(self) -> None:
        self._closed = True
        self._sinks.clear()
        self._background.shutdown()
        if not self.already_committed:
            remove_tree(self._staging)
        self._lock.release()

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.abort()

    def __repr__(self) -> str:
        state = "committed" if self.committed else "closed" if self._closed else "open"
        return f"RunWriter({self._what()}, {state})"


class PartWriter:
    """Writes the rows of one part of a unit into ``directory`` (from :meth:`RunWriter.part_dir`): the
    run-scope tables of a run read by parts, or the ``scope`` tables (``features``) of a run's features
    computed by frame batches.

    Same checks as :meth:`RunWriter.append` (rows are validated against the table schemas here, in
    the task that produces them), same bounded buffering; no lock and no commit of its own: the run's
    writer holds the lock and adopts the part (:meth:`RunWriter.append_part`). Whatever was in
    ``directory`` is removed first, so a retried task writes its part afresh. Use it as a context
    manager: :meth:`close` on success; an exception leaves the directory to the run's writer, which
    removes it with the rest of its staging.
    """

    def __init__(self, directory: Path, scope: Scope = "run") -> None:
        self.directory = Path(directory)
        self.scope = scope
        remove_tree(self.directory)
        try:
            self.directory.mkdir(parents=True)
        except OSError as err:
            raise StoreError(f"cannot create the part directory {self.directory} ({err.strerror}); "
                             "is the run still being written?") from err
        self._sinks: dict[str, _TableSink] = {}
        self._background = _Background()
        self._closed = False

    def append(self, table: str, columns: TableData) -> None:
        """Validate one batch of rows of a run-scope ``table`` and stream it to the part's file."""
        if self._closed:
            raise StoreError(f"part writer for {self.directory} is closed")
        schema = TABLES.get(table)
        if schema is None or schema.scope != self.scope:
            raise StoreError(f"table {table!r} is not a {self.scope} table; this part holds {self.scope} "
                             "tables only")
        data = to_table(schema, columns, fill={"run_id": "part"})
        sink = self._sinks.get(table)
        if sink is None:
            sink = _TableSink(schema, layout.table_file(self.directory, table), self._background)
            self._sinks[table] = sink
        try:
            sink.add(data)
        except OSError as err:
            raise StoreError(f"cannot write {sink.path} ({err.strerror}); is the disk full?") from err

    @property
    def rows(self) -> dict[str, int]:
        """Rows appended so far, per table."""
        return {name: sink.rows for name, sink in self._sinks.items()}

    def close(self) -> None:
        """Write every table's last rows and close the files."""
        if self._closed:
            return
        self._closed = True
        try:
            for sink in self._sinks.values():
                sink.flush()
            for sink in self._sinks.values():
                sink.close()
        except OSError as err:
            raise StoreError(f"cannot write the part {self.directory} ({err.strerror})") from err
        finally:
            self._background.shutdown()

    def __enter__(self) -> PartWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            self.close()
            return
        self._closed = True
        for sink in self._sinks.values():
            sink.discard()
        self._background.shutdown()
