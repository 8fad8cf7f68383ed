"""The evaluations of models on this store's runs: how a model scores on a campaign.

``workbench evaluate`` scores a model (often one fitted on another store) on the labelled runs of
this store and records the result here, one row per model: ``<root>/evaluations/<model_id>.parquet``
(paths in :mod:`workbench.store.layout`). Evaluating the same model again replaces its row (the
latest evaluation wins). The row says which model (its id, the store it was fitted on, its file),
when, on how many runs and frames, and the metrics under their own names; ``metrics_json`` holds the
whole evaluation (per-run rows and the model's in-campaign figures included)::

    store.evaluations.record(row)      # the row's evaluated_ns
    store.evaluations.table()          # every row, the latest evaluation first
    store.query("SELECT model_id, r2_moved, mae_moved_n FROM evaluations ORDER BY evaluated_ns DESC")
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Final, Literal

from workbench.store import layout
from workbench.store.batch import to_table
from workbench.store.lock import FileLock
from workbench.store.rowfiles import RowFileTable

__all__ = ["EVALUATIONS_TABLE", "EvaluationLog"]

EVALUATIONS_TABLE: Final = "evaluations"


class EvaluationLog(RowFileTable):
    """The ``evaluations`` table of the store at ``root``: one row file per evaluated model; its
    :meth:`table` lists the latest evaluation first."""

    TABLE = EVALUATIONS_TABLE
    ORDER = "evaluated_ns"
    WHAT = "evaluation row"
    REDO = "run 'workbench evaluate' again"

    def __init__(self, root: Path, *, readonly: bool = False) -> None:
        super().__init__(root, layout.evaluations_dir(root), readonly=readonly)

    def record(self, row: Mapping[str, object], *, now_ns: int | None = None) -> int:
        """Write the evaluation ``row`` (every column of the ``evaluations`` table except
        ``evaluated_ns``, which is filled in and returned), replacing an earlier evaluation of the
        same model."""
        self.writable_folder()
        model_id = str(row["model_id"])
        row_file = layout.evaluation_row_file(self.root, model_id)
        evaluated = time.time_ns() if now_ns is None else now_ns
        table = to_table(self.schema, {k: [v] for k, v in {**row, "evaluated_ns": evaluated}.items()})
        with FileLock(layout.lock_path(self.root, f"evaluation-{model_id}")):
            self.write_row(row_file, table)
        return evaluated

    def check(self) -> Sequence[tuple[Path, Literal["unreadable"], str]]:
        """The row files that cannot be read, as (path, ``unreadable``, detail)."""
        return [(path, "unreadable", why) for path, why in self.unreadable()]
