"""store: table schemas with versions, the on-disk layout, atomic run commits and DuckDB queries.

The store is defined by its schemas (:data:`TABLES`) and its layout (:mod:`workbench.store.layout`);
it works on plain numpy arrays and Arrow tables and knows nothing of bags, decoders or features::

    store = Store.open(root, create=True)
    with store.begin_run(run_id) as writer:
        if not writer.already_committed:
            writer.append("wrench", {"stamp_ns": t_ns, "log_time_ns": t_ns, "topic": "/ft", ...})
            writer.set_provenance(config=config_dict)
            writer.commit()
    store.query("SELECT count(*) FROM wrench")

Labels are append-only events in the store's SQLite database (:class:`LabelLog`, ``store.labels``);
the current labels are the ``labels`` view of every DuckDB connection::

    store.labels.write([LabelChange(run_id, "terrain", "flat")], author="ana", source="cli set")
    store.query("SELECT run_id, terrain, valid FROM labels")

Models fitted from the store are registered in it (:class:`ModelRegistry`, ``store.models``; the
``models`` table), the latest one being the default model of the commands::

    store.models.latest()              # ModelEntry(model_id, created_ns, fitted_ns, path) or None

Models scored on the store's runs by ``workbench evaluate`` are its ``evaluations`` table
(:class:`EvaluationLog`, ``store.evaluations``), one row per model, the latest evaluation of it.

Runs are named by id, unique id prefix, bag name or path through one resolver
(:mod:`workbench.store.runs`); the ``run_names`` view gives each run's short id and bag name::

    store.resolve_runs(["sim_uphill_rock3_run003", "c7f8f9a2"])  # -> two run ids
    store.query("SELECT n.name, r.health FROM runs r JOIN run_names n USING (run_id)")
"""

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from workbench.store.atomic import (
        atomic_path,
        write_bytes_atomic,
        write_json_atomic,
        write_parquet_atomic,
        write_pickle_atomic,
        write_text_atomic,
    )
    from workbench.store.batch import ColumnData, TableData
    from workbench.store.check import Problem, StoreCheck, set_aside, verify_store
    from workbench.store.evaluations import EVALUATIONS_TABLE, EvaluationLog
    from workbench.store.inputs import InputKey
    from workbench.store.labels import (
        LABEL_FIELDS,
        LABELS_SCHEMA_VERSION,
        Label,
        LabelChange,
        LabelEvent,
        LabelField,
        LabelLog,
        LabelValue,
        WriteResult,
        label_view_schema,
        labels_document,
    )
    from workbench.store.layout import STORE_FILE
    from workbench.store.models import MODELS_TABLE, ModelEntry, ModelNameError, ModelRegistry
    from workbench.store.runs import (
        BAG_SUFFIXES,
        MIN_PREFIX,
        SHORT_ID_LENGTH,
        AmbiguousRunError,
        RunName,
        RunNameError,
        RunNotFoundError,
        bag_name,
        bag_stem,
        resolve_run,
        resolve_runs,
        short_id,
    )
    from workbench.store.schemas import (
        STORE_SCHEMA_VERSION,
        TABLES,
        Column,
        Scope,
        TableSchema,
        tables_in_scope,
        write_schema_files,
    )
    from workbench.store.store import ExportFormat, Store
    from workbench.store.views import RUN_NAMES_VIEW, QueryRefusedError, check_read_only, sql_list, sql_string
    from workbench.store.writer import PartWriter, RunWriter

_SUBMODULES: dict[str, tuple[str, ...]] = {
    "atomic": (
        "atomic_path", "write_bytes_atomic", "write_json_atomic", "write_parquet_atomic",
        "write_pickle_atomic", "write_text_atomic",
    ),
    "batch": ("ColumnData", "TableData"),
    "check": ("Problem", "StoreCheck", "set_aside", "verify_store"),
    "evaluations": ("EVALUATIONS_TABLE", "EvaluationLog"),
    "inputs": ("InputKey",),
    "labels": (
        "LABEL_FIELDS", "LABELS_SCHEMA_VERSION", "Label", "LabelChange", "LabelEvent", "LabelField",
        "LabelLog", "LabelValue", "WriteResult", "label_view_schema", "labels_document",
    ),
    "layout": ("STORE_FILE",),
    "models": ("MODELS_TABLE", "ModelEntry", "ModelNameError", "ModelRegistry"),
    "runs": (
        "BAG_SUFFIXES", "MIN_PREFIX", "SHORT_ID_LENGTH", "AmbiguousRunError", "RunName", "RunNameError",
        "RunNotFoundError", "bag_name", "bag_stem", "resolve_run", "resolve_runs", "short_id",
    ),
    "schemas": (
        "STORE_SCHEMA_VERSION", "TABLES", "Column", "Scope", "TableSchema", "tables_in_scope",
        "write_schema_files",
    ),
    "store": ("ExportFormat", "Store"),
    "views": ("RUN_NAMES_VIEW", "QueryRefusedError", "check_read_only", "sql_list", "sql_string"),
    "writer": ("PartWriter", "RunWriter"),
}
"""Each public name's submodule: ``workbench.store`` imports a submodule when one of its names is
first used, so that ``from workbench.store import Store`` (ingest) leaves the label database, the model
registry, the store check and the query views out until they are used."""

_HOME = {name: module for module, names in _SUBMODULES.items() for name in names}


def __getattr__(name: str) -> Any:
    module = _HOME.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_HOME])


__all__ = [
    "BAG_SUFFIXES",
    "EVALUATIONS_TABLE",
    "LABELS_SCHEMA_VERSION",
    "LABEL_FIELDS",
    "MIN_PREFIX",
    "MODELS_TABLE",
    "RUN_NAMES_VIEW",
    "SHORT_ID_LENGTH",
    "STORE_FILE",
    "STORE_SCHEMA_VERSION",
    "TABLES",
    "AmbiguousRunError",
    "Column",
    "ColumnData",
    "EvaluationLog",
    "ExportFormat",
    "InputKey",
    "Label",
    "LabelChange",
    "LabelEvent",
    "LabelField",
    "LabelLog",
    "LabelValue",
    "ModelEntry",
    "ModelNameError",
    "ModelRegistry",
    "PartWriter",
    "Problem",
    "QueryRefusedError",
    "RunName",
    "RunNameError",
    "RunNotFoundError",
    "RunWriter",
    "Scope",
    "Store",
    "StoreCheck",
    "TableData",
    "TableSchema",
    "WriteResult",
    "atomic_path",
    "bag_name",
    "bag_stem",
    "check_read_only",
    "label_view_schema",
    "labels_document",
    "resolve_run",
    "resolve_runs",
    "set_aside",
    "short_id",
    "sql_list",
    "sql_string",
    "tables_in_scope",
    "verify_store",
    "write_bytes_atomic",
    "write_json_atomic",
    "write_parquet_atomic",
    "write_pickle_atomic",
    "write_schema_files",
    "write_text_atomic",
]
