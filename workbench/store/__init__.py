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
"""

from workbench.store.batch import ColumnData, TableData
from workbench.store.inputs import InputKey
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
from workbench.store.writer import RunWriter

__all__ = [
    "STORE_SCHEMA_VERSION",
    "TABLES",
    "Column",
    "ColumnData",
    "ExportFormat",
    "InputKey",
    "RunWriter",
    "Scope",
    "Store",
    "TableData",
    "TableSchema",
    "tables_in_scope",
    "write_schema_files",
]
