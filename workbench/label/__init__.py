"""label: run labels as append-only events, from the command line and a local web labelling page.

The events live in the store (:class:`workbench.store.LabelLog`); this layer adds what values a
label may take (:class:`Vocabulary`, extensible by a project's ``[labels]`` config), a desk that
both the command line and the page work through (:class:`LabelDesk`: runs by id, prefix or file
name, validated writes, run data for viewing), label files, name patterns, and the web server::

    desk = LabelDesk(Store.open(root), load_vocabulary(config_path))
    run = desk.resolve("sim_flat_rock2_run007")
    desk.write([desk.change(run.run_id, "terrain", "flat")], author="ana", source="cli set")
    with LabelServer(desk, author="ana@web") as server:
        server.serve_forever(on_ready=print)

``python -m workbench.label [OUT_DIR]`` regenerates ``schemas/labels``.
"""

from workbench.label.desk import BAG_SUFFIXES, CloudFrame, LabelDesk, PushMark, RunInfo, UnknownRunError
from workbench.label.labelfile import (
    EXPORT_COLUMNS,
    PlannedChange,
    label_rows,
    plan_changes,
    read_label_csv,
    write_label_csv,
)
from workbench.label.names import NAME_FIELDS, NamePattern
from workbench.label.server import LabelServer, create_app, is_loopback
from workbench.label.trace import ForceTrace, force_trace
from workbench.label.vocabulary import (
    REQUIRED_FIELDS,
    VOCABULARY_VERSION,
    LabelInputError,
    LabelsConfig,
    Vocabulary,
    load_vocabulary,
    vocabulary_document,
    write_label_schema_files,
)

__all__ = [
    "BAG_SUFFIXES",
    "EXPORT_COLUMNS",
    "NAME_FIELDS",
    "REQUIRED_FIELDS",
    "VOCABULARY_VERSION",
    "CloudFrame",
    "ForceTrace",
    "LabelDesk",
    "LabelInputError",
    "LabelServer",
    "LabelsConfig",
    "NamePattern",
    "PlannedChange",
    "PushMark",
    "RunInfo",
    "UnknownRunError",
    "Vocabulary",
    "create_app",
    "force_trace",
    "is_loopback",
    "label_rows",
    "load_vocabulary",
    "plan_changes",
    "read_label_csv",
    "vocabulary_document",
    "write_label_csv",
    "write_label_schema_files",
]
