"""The store: open or create it, list and read committed runs, write new ones, query with DuckDB."""

from __future__ import annotations

import functools
import json
import os
import tempfile
import time
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import pyarrow as pa
import pyarrow.parquet as pq

from workbench.core.errors import StoreError
from workbench.store import layout
from workbench.store.atomic import atomic_path, fsync_dir, remove_tree, write_json_atomic
from workbench.store.inputs import InputCache, InputKey
from workbench.store.lock import FileLock
from workbench.store.schemas import STORE_SCHEMA_VERSION, TABLES, TableSchema
from workbench.store.writer import RunWriter, recover_unit

if TYPE_CHECKING:
    import duckdb

    from workbench.store.evaluations import EvaluationLog
    from workbench.store.labels import LabelLog
    from workbench.store.models import ModelRegistry
    from workbench.store.runs import RunName

__all__ = ["STORE_FORMAT", "ExportFormat", "Store"]

STORE_FORMAT = "workbench-store"
ExportFormat = Literal["parquet", "csv", "json"]
_READ_RETRIES = 5


def _version_message(root: Path, found: int) -> str:
    if found < STORE_SCHEMA_VERSION:
        return (f"store at {root} has schema version {found}, but this workbench reads version "
                f"{STORE_SCHEMA_VERSION}; re-ingest the bags into a new store (workbench ingest --store "
                "NEW_DIR ...) or read it with the older workbench that wrote it")
    return (f"store at {root} has schema version {found}, newer than this workbench understands "
            f"({STORE_SCHEMA_VERSION}); upgrade the workbench (pip install -U workbench) to read it")


_REDO: dict[str, str] = {
    "replays": "replay it again (workbench replay {run})",
    "replay_traces": "replay it again (workbench replay {run})",
    "push_events": "find its pushes again (workbench push-events --force --runs {run})",
    "predictions": "predict again (workbench predict --runs {run})",
}


def redo_advice(schema: TableSchema, run_id: str) -> str:
    """What makes ``schema``'s rows of ``run_id`` again: the command that writes that table (a
    replay, the push events, the features), or a re-ingest for the tables ingest writes."""
    if schema.name in _REDO:
        return _REDO[schema.name].format(run=run_id)
    if schema.scope == "features":
        return f"recompute its features (workbench features --force --runs {run_id})"
    return "re-ingest it with --force"


class Store:
    """A feature store on disk (layout in :mod:`workbench.store.layout`).

    Open it with :meth:`open`. A store opened read-only can be read and queried but not written; a
    writable one checks on opening that the directory is writable and sweeps staging directories
    left by writers that died.
    """

    def __init__(self, root: Path, *, readonly: bool = False) -> None:
        """Use :meth:`open`; this constructor does not check anything."""
        self.root = root
        self.readonly = readonly
        self._inputs = InputCache(layout.inputs_db(root), readonly=readonly)
        self._snapshot: duckdb.DuckDBPyConnection | None = None

    # The label log, the model registry and the evaluations are made (and their modules imported) on
    # first use: an ingest uses none of them. Making one touches no file.

    @functools.cached_property
    def labels(self) -> LabelLog:
        """The label event log (``labels.sqlite``); its current labels are the ``labels`` view."""
        from workbench.store.labels import LabelLog

        return LabelLog(layout.labels_db(self.root), readonly=self.readonly)

    @functools.cached_property
    def models(self) -> ModelRegistry:
        """The model registry (``models/``); its rows are the ``models`` table."""
        from workbench.store.models import ModelRegistry

        return ModelRegistry(self.root, readonly=self.readonly)

    @functools.cached_property
    def evaluations(self) -> EvaluationLog:
        """Models scored on the store's runs (``evaluations/``); its rows are the ``evaluations`` table."""
        from workbench.store.evaluations import EvaluationLog

        return EvaluationLog(self.root, readonly=self.readonly)

    # -- opening ---------------------------------------------------------------------------------

    @classmethod
    def open(cls, root: Path, *, create: bool = False, readonly: bool = False) -> Store:
        """Open the store at ``root``; with ``create``, make it when missing (a new or empty directory).

        Raises :class:`StoreError` when there is no store (and ``create`` is False), the directory is
        not a store, it is not writable (unless ``readonly``), or its schema version differs from
        :data:`STORE_SCHEMA_VERSION` (the message says how to upgrade).
        """
        root = Path(root).expanduser().resolve()
        marker = root / layout.STORE_FILE
        if not root.exists():
            if not create:
                raise StoreError(f"no store at {root}; run 'workbench ingest' first or pass --store")
            try:
                root.mkdir(parents=True, exist_ok=True)
            except OSError as err:
                raise StoreError(f"cannot create a store at {root} ({err.strerror}); check permissions or "
                                 "pass --store with another directory") from err
        if not root.is_dir():
            raise StoreError(f"{root} is not a directory, so it cannot hold a store; pass --store with a "
                             "directory")
        if not marker.exists():
            cls._create_marker(root, create=create)
        doc = cls._read_marker(marker)
        found = doc.get("schema_version")
        if not isinstance(found, int) or isinstance(found, bool):
            raise StoreError(f"{marker}: schema_version is {found!r}, not an integer; the store marker is "
                             "damaged")
        if found != STORE_SCHEMA_VERSION:
            raise StoreError(_version_message(root, found))
        store = cls(root, readonly=readonly)
        if not readonly:
            store._prepare_for_writing()
        return store

    @staticmethod
    def _create_marker(root: Path, *, create: bool) -> None:
        others = [p.name for p in root.iterdir() if not p.name.startswith(f".{layout.STORE_FILE}.tmp-")]
        if not create:
            if not others:
                raise StoreError(f"no store at {root}; run 'workbench ingest' first or pass --store")
            raise StoreError(f"{root} is not a workbench store (no {layout.STORE_FILE}); pass --store with a "
                             "store directory")
        if others:
            raise StoreError(f"{root} is not empty and has no {layout.STORE_FILE}, so it is not a workbench "
                             "store; pick a new or empty directory for the store")
        doc = {"format": STORE_FORMAT, "schema_version": STORE_SCHEMA_VERSION, "created_ns": time.time_ns()}
        try:
            write_json_atomic(root / layout.STORE_FILE, doc)
        except OSError as err:
            raise StoreError(f"cannot create a store at {root} ({err.strerror}); check permissions or pass "
                             "--store with another directory") from err

    @staticmethod
    def _read_marker(marker: Path) -> dict[str, object]:
        try:
            doc = json.loads(marker.read_text(encoding="utf-8"))
        except OSError as err:
            raise StoreError(f"cannot read {marker} ({err.strerror})") from err
        except ValueError as err:
            raise StoreError(f"{marker} is not valid JSON ({err}); the store marker is damaged") from err
        if not isinstance(doc, dict) or doc.get("format") != STORE_FORMAT:
            raise StoreError(f"{marker.parent} is not a workbench store ({marker.name} does not say "
                             f"format {STORE_FORMAT!r})")
        return doc

    def _prepare_for_writing(self) -> None:
        try:
            for d in (layout.runs_dir(self.root), layout.features_dir(self.root),
                      layout.staging_dir(self.root), layout.locks_dir(self.root)):
                d.mkdir(exist_ok=True)
            fd, probe = tempfile.mkstemp(dir=layout.staging_dir(self.root), prefix=".probe-")
            os.close(fd)
            Path(probe).unlink()
        except OSError as err:
            raise StoreError(f"store at {self.root} is not writable ({err.strerror}); check its permissions "
                             "or pass --store with a writable directory") from err
        self.sweep()

    def sweep(self) -> list[str]:
        """Remove staging entries whose writer died (its lock is free); return their names."""
        if self.readonly:
            return []
        swept: list[str] = []
        staging = layout.staging_dir(self.root)
        if not staging.is_dir():
            return swept
        for entry in sorted(staging.iterdir()):
            name = entry.name
            if name.startswith("."):
                continue
            stem = name.removesuffix(".old").removesuffix(".deleted")
            run_id, _, key = stem.partition("@")
            try:
                layout.stem_of(run_id, key or None)
            except StoreError:
                continue  # not ours: leave it for a human
            lock = FileLock(layout.lock_path(self.root, stem))
            if not lock.acquire(blocking=False):
                continue  # a live writer
            try:
                if entry.exists():
                    recover_unit(self.root, stem)
                    swept.append(name)
            finally:
                lock.release()
        return swept

    # -- reading ---------------------------------------------------------------------------------

    def _units_dir(self, scope_key: str | None) -> Path:
        if scope_key is None:
            return layout.runs_dir(self.root)
        return layout.features_dir(self.root) / layout.check_name("config hash", scope_key)

    @staticmethod
    def _names(directory: Path) -> list[str]:
        if not directory.is_dir():
            return []
        return sorted(p.name for p in directory.iterdir() if p.is_dir() and not p.name.startswith("."))

    def run_ids(self, scope_key: str | None = None) -> list[str]:
        """Committed runs, sorted (with ``scope_key``: runs with features under that config hash)."""
        return self._names(self._units_dir(scope_key))

    def feature_keys(self) -> list[str]:
        """Config hashes that have features committed for at least one run, sorted."""
        return [k for k in self._names(layout.features_dir(self.root)) if self.run_ids(k)]

    def has_run(self, run_id: str, scope_key: str | None = None) -> bool:
        """Whether the run (with ``scope_key``: its features under that config) is committed."""
        return layout.unit_dir(self.root, run_id, scope_key).is_dir()

    def run_names(self) -> list[RunName]:
        """Every committed run's id and bag path (``runs.source_path``), by run id."""
        from workbench.store.runs import RunName

        data = self.table("runs").select(["run_id", "source_path"]).to_pylist()
        return sorted((RunName(str(r["run_id"]), str(r["source_path"])) for r in data),
                      key=lambda r: r.run_id)

    def resolve_runs(self, names: Iterable[str]) -> list[str]:
        """The ids of the committed runs ``names`` mean, in order, each once: a name is a run id, a
        unique id prefix, a bag name (with or without its suffix) or a path to the bag (see
        :mod:`workbench.store.runs`). A :class:`~workbench.store.runs.RunNameError` (a StoreError
        with exit status 2) for a name that matches no run or several."""
        wanted = list(names)
        if not wanted:
            return []
        known = set(self.run_ids())
        if all(n in known for n in wanted):  # plain run ids: no need to read the runs table
            return list(dict.fromkeys(wanted))
        from workbench.store.runs import resolve_runs

        return resolve_runs(wanted, self.run_names(), where=f"the store at {self.root}")

    def resolve_run(self, name: str) -> str:
        """The id of the one committed run ``name`` means (see :meth:`resolve_runs`)."""
        [run_id] = self.resolve_runs([name])
        return run_id

    def _no_run(self, run_id: str, scope_key: str | None) -> StoreError:
        where = "" if scope_key is None else f" with features under config {scope_key!r}"
        return StoreError(f"no run {run_id!r}{where} in the store at {self.root}; list runs with "
                          "'workbench runs'")

    def manifest(self, run_id: str, scope_key: str | None = None) -> dict[str, object]:
        """The manifest of a committed run (or of its features under ``scope_key``)."""
        path = layout.manifest_path(layout.unit_dir(self.root, run_id, scope_key))
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise self._no_run(run_id, scope_key) from None
        except (OSError, ValueError) as err:
            raise StoreError(f"cannot read {path} ({err}); the run is damaged: delete it and ingest again"
                             ) from err
        if not isinstance(doc, dict):
            raise StoreError(f"{path} is not a JSON object; the run is damaged: delete it and ingest again")
        return doc

    def _schema(self, name: str) -> TableSchema:
        schema = TABLES.get(name)
        if schema is None:
            raise StoreError(f"unknown table {name!r} (tables: {', '.join(TABLES)})")
        return schema

    def _units(self, schema: TableSchema, run_ids: Sequence[str] | None,
               scope_key: str | None) -> list[tuple[str, str | None]]:
        if schema.scope == "run":
            wanted = self.run_ids() if run_ids is None else list(run_ids)
            for rid in wanted:
                if not self.has_run(rid):
                    raise self._no_run(rid, None)
            return [(rid, None) for rid in wanted]
        keys = self.feature_keys() if scope_key is None else [scope_key]
        units: list[tuple[str, str | None]] = []
        for key in keys:
            present = set(self.run_ids(key))
            ids = sorted(present) if run_ids is None else [r for r in run_ids if r in present]
            units.extend((rid, key) for rid in ids)
        for rid in run_ids or ():
            if not self.has_run(rid) and not any(r == rid for r, _ in units):
                raise self._no_run(rid, scope_key)
        return units

    def _read_unit(self, schema: TableSchema, run_id: str, scope_key: str | None) -> pa.Table | None:
        unit = layout.unit_dir(self.root, run_id, scope_key)
        for _attempt in range(_READ_RETRIES):
            try:
                manifest = json.loads(layout.manifest_path(unit).read_text(encoding="utf-8"))
                entry = manifest["tables"].get(schema.name)
                if entry is None:
                    return schema.empty()  # a unit written before the table existed
                version = entry.get("table_version")
                if not schema.readable_from(version):
                    raise StoreError(
                        f"run {run_id!r} stores table {schema.name!r} in version {entry.get('table_version')}"
                        f", but this workbench reads version {schema.version}; {redo_advice(schema, run_id)}")
                data = pq.read_table(layout.table_file(unit, schema.name))
                if version != schema.version:
                    data = schema.upgrade(data, int(version))
            except FileNotFoundError:
                if not unit.is_dir():
                    return None  # deleted while we read
                time.sleep(0.01)  # being replaced: the new unit is moving into place
                continue
            except (OSError, ValueError, KeyError, AttributeError, pa.ArrowException) as err:
                if isinstance(err, StoreError):
                    raise
                raise StoreError(f"cannot read table {schema.name!r} of run {run_id!r} in {unit} ({err}); "
                                 "the run is damaged: delete it and ingest again") from err
            try:
                return data.select(schema.column_names).cast(schema.schema)
            except (KeyError, pa.ArrowException) as err:
                raise StoreError(f"table {schema.name!r} of run {run_id!r} does not match its schema "
                                 f"({err}); {redo_advice(schema, run_id)}") from err
        raise StoreError(f"run {run_id!r} kept changing while table {schema.name!r} was read; try again")

    def table(self, name: str, run_ids: Sequence[str] | None = None, *,
              scope_key: str | None = None) -> pa.Table:
        """All rows of table ``name`` (of the given runs; features tables: of every or one config hash).

        Rows come run by run in ``run_ids`` order (sorted run ids by default), with exactly the
        table's schema.
        """
        schema = self._schema(name)
        if schema.scope == "store":
            if run_ids is not None:
                raise StoreError(f"table {name!r} is not kept per run: read or export it without runs")
            from workbench.store.evaluations import EVALUATIONS_TABLE

            return self.evaluations.table() if name == EVALUATIONS_TABLE else self.models.table()
        parts = [t for rid, key in self._units(schema, run_ids, scope_key)
                 if (t := self._read_unit(schema, rid, key)) is not None]
        if not parts:
            return schema.empty()
        return pa.concat_tables(parts) if len(parts) > 1 else parts[0]

    def connect(self, *, allow_write: bool = False) -> duckdb.DuckDBPyConnection:
        """An in-memory DuckDB connection with one view per table over the committed Parquet files,
        and the ``labels`` view of the current labels (a snapshot taken now).

        The connection is locked down (see :func:`~workbench.store.views.lock_down`): it reads files
        only under the store's ``runs/``, ``features/`` and ``models/`` folders, opens no other file,
        database or extension, and its settings cannot be changed. It can still register Arrow tables and make
        temporary views. ``allow_write`` leaves DuckDB's full access on (nothing protects the store)."""
        import duckdb  # heavy: kept out of 'workbench --help'

        from workbench.store.views import create_views, lock_down, register_labels

        con = duckdb.connect(":memory:")
        try:
            create_views(con, self.root)
            register_labels(con, self.labels.table())
            if not allow_write:
                lock_down(con, self.root)
        except duckdb.Error as err:
            con.close()
            raise StoreError(f"cannot read the store at {self.root} ({_one_line(err)})") from err
        except StoreError:
            con.close()
            raise
        return con

    @contextmanager
    def snapshot(self) -> Iterator[Store]:
        """Read-only queries inside the block share one connection (:meth:`connect`'s views are
        made once, not per query: that costs a third of a second on a 90-run store).

        For reads that do not depend on writes made inside the block: the labels view and the
        tables that had no rows yet are as they were when the block began (tables with files are
        read at query time). Nested blocks share the outer one's connection."""
        if self._snapshot is not None:
            yield self
            return
        self._snapshot = self.connect()
        try:
            yield self
        finally:
            con, self._snapshot = self._snapshot, None
            con.close()

    def query(self, sql: str, *, allow_write: bool = False) -> pa.Table:
        """Run ``sql`` over the table views; StoreError with DuckDB's message for bad SQL.

        Read-only unless ``allow_write``: a statement that is not a query (COPY, ATTACH, INSTALL,
        SET, CREATE, INSERT, ...) raises :class:`~workbench.store.views.QueryRefusedError` before
        anything runs, and so does reading a file outside the store (on a :meth:`connect`
        connection). With ``allow_write`` any DuckDB statement runs, including ones that overwrite
        the store's files."""
        import duckdb

        from workbench.store.views import QueryRefusedError, check_read_only

        shared = self._snapshot if not allow_write else None
        con = shared if shared is not None else self.connect(allow_write=allow_write)
        try:
            if not allow_write:
                check_read_only(con, sql)
            rel = con.sql(sql)
            return pa.table({}) if rel is None else rel.to_arrow_table()
        except duckdb.PermissionException as err:
            raise QueryRefusedError(f"query refused: {_one_line(err)}; the store is queried read-only and "
                                    "only its own files can be read; pass --allow-write to lift this"
                                    ) from err
        except duckdb.Error as err:
            raise StoreError(f"query failed: {_one_line(err)}") from err
        finally:
            if shared is None:
                con.close()

    def export(self, table: str, fmt: ExportFormat, out: Path, *,
               run_ids: Sequence[str] | None = None, scope_key: str | None = None) -> int:
        """Write ``table`` (or the rows of ``run_ids``; features: of config ``scope_key``) to ``out``.

        Returns the row count. ``parquet`` keeps the schema; ``csv`` has a header row, empty cells
        for nulls and list cells as JSON; ``json`` is one JSON array of row objects (NaN and
        infinities become null). The file appears atomically (written beside ``out``, then renamed).
        """
        data = self.table(table, run_ids, scope_key=scope_key)
        out = Path(out)
        if not out.parent.is_dir():
            raise StoreError(f"cannot export to {out}: directory {out.parent} does not exist")
        if fmt not in ("parquet", "csv", "json"):
            raise StoreError(f"unknown export format {fmt!r} (formats: parquet, csv, json)")
        try:
            with atomic_path(out) as tmp:
                if fmt == "parquet":
                    pq.write_table(data, tmp, compression="zstd")
                elif fmt == "csv":
                    import pyarrow.csv as pcsv

                    pcsv.write_csv(_csv_ready(data), tmp)
                else:
                    _write_json(data, tmp)
        except OSError as err:
            raise StoreError(f"cannot export to {out} ({err.strerror})") from err
        return int(data.num_rows)

    # -- writing ---------------------------------------------------------------------------------

    def _check_writable(self) -> None:
        if self.readonly:
            raise StoreError(f"the store at {self.root} was opened read-only")

    def begin_run(self, run_id: str, *, force: bool = False, scope_key: str | None = None) -> RunWriter:
        """Start writing a run (``scope_key=None``) or its features under config hash ``scope_key``.

        Blocks until the unit's lock is free. When the unit is committed already, the writer has
        ``already_committed`` True (unless ``force``: then ``replaces`` is True and the commit
        replaces it atomically). See :class:`RunWriter`.
        """
        self._check_writable()
        layout.stem_of(run_id, scope_key)
        return RunWriter(self.root, run_id, scope_key=scope_key, force=force)

    def delete_run(self, run_id: str, scope_key: str | None = None) -> None:
        """Delete a run and its features under every config (with ``scope_key``: only those features).

        Each unit disappears atomically (renamed into staging under its lock, then removed).
        """
        self._check_writable()
        units: list[str | None] = [scope_key] if scope_key is not None else [None, *self._feature_dirs()]
        found = False
        for key in units:
            found |= self._delete_unit(run_id, key)
        if not found:
            raise self._no_run(run_id, scope_key)
        if scope_key is None:
            self._inputs.forget_run(run_id)

    def _feature_dirs(self) -> list[str]:
        return self._names(layout.features_dir(self.root))

    def _delete_unit(self, run_id: str, scope_key: str | None) -> bool:
        stem = layout.stem_of(run_id, scope_key)
        target = layout.unit_dir(self.root, run_id, scope_key)
        if not target.is_dir():
            return False
        with FileLock(layout.lock_path(self.root, stem)):
            recover_unit(self.root, stem)
            if not target.is_dir():
                return False
            doomed = layout.staging_path(self.root, stem, "deleted")
            try:
                target.rename(doomed)
            except OSError as err:
                raise StoreError(f"cannot delete {target} ({err.strerror})") from err
            fsync_dir(target.parent)
            remove_tree(doomed)
        return True

    # -- input cache -----------------------------------------------------------------------------

    def lookup_input(self, key: InputKey) -> str | None:
        """The run id of an input seen before with the same path, size and mtime (None if not committed)."""
        run_id = self._inputs.lookup(key)
        if run_id is None or not self.has_run(run_id):
            return None
        return run_id

    def remember_input(self, key: InputKey, run_id: str) -> None:
        """Remember that the input ``key`` has the content hash ``run_id``."""
        self._check_writable()
        layout.check_name("run id", run_id)
        self._inputs.remember(key, run_id)

    def fingerprint(self) -> str:
        """A hash of every committed table file (path, size, modification time), 32 hex digits.

        Committed units are renamed into place and never written in place, so the hash changes
        exactly when a run or a run's derived tables are added, replaced or deleted; the label log
        is not part of it (hash its current labels for that). Cheap: one ``stat`` per file."""
        import hashlib

        h = hashlib.blake2b(digest_size=16)
        for top in (layout.runs_dir(self.root), layout.features_dir(self.root)):
            if not top.is_dir():
                continue
            for path in sorted(top.rglob("*")):
                if path.is_file():
                    st = path.stat()
                    h.update(f"{path.relative_to(self.root)}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
        return h.hexdigest()

    def __repr__(self) -> str:
        return f"Store({str(self.root)!r}{', readonly' if self.readonly else ''})"


def _one_line(err: BaseException) -> str:
    """DuckDB's message on one line, without the echo of the SQL and its caret marker."""
    kept = []
    for line in str(err).splitlines():
        if line.startswith("LINE "):
            break
        if line.strip():
            kept.append(line.strip())
    return " ".join(kept) or type(err).__name__


def _csv_ready(data: pa.Table) -> pa.Table:
    """Lists become JSON text (Arrow's CSV writer has no list type)."""
    for i, f in enumerate(data.schema):
        if pa.types.is_list(f.type):
            text = pa.array([None if v is None else json.dumps(v) for v in data.column(i).to_pylist()],
                            type=pa.string())
            data = data.set_column(i, pa.field(f.name, pa.string(), nullable=f.nullable), text)
    return data


def _write_json(data: pa.Table, path: Path) -> None:
    """One JSON array of row objects, written by DuckDB (fast); NaN and infinities become null."""
    import duckdb

    from workbench.store.views import sql_string

    cols = []
    for f in data.schema:
        ident = '"' + f.name.replace('"', '""') + '"'
        if pa.types.is_floating(f.type):
            cols.append(f"CASE WHEN isfinite({ident}) THEN {ident} END AS {ident}")
        else:
            cols.append(ident)
    con = duckdb.connect(":memory:")
    try:
        con.register("export_source", data)
        select = f"SELECT {', '.join(cols)} FROM export_source"
        con.execute(f"COPY ({select}) TO {sql_string(str(path))} (FORMAT json, ARRAY true)")
    except duckdb.Error as err:
        raise StoreError(f"cannot export to {path} ({_one_line(err)})") from err
    finally:
        con.close()
