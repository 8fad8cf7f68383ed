"""The training table: one row per frame with the target obstacle's features and the run's labels.

As in the study, every point-cloud frame of a run is a sample labelled with the run's f_max (the
largest push peak in the run's ``push_events`` for the push config; with a labelled push window,
the largest peak inside it). Terrain, rock and validity come from the labels (see
:mod:`workbench.analysis.labels`); the outcome is a person's label, else the simulator's truth, else
the detector's guess (``moved`` when any push looked moved, ``not_moved`` when one was held at the
limit, else ``unknown``), and ``outcome_source`` says which. Runs labelled invalid are left out, as
are runs without a target obstacle or without a push; :attr:`Dataset.dropped` says which and why.
Runs an earlier stage failed on (their push detection raised) are handed in as ``failed`` and left
out too, with their reasons in :attr:`Dataset.skipped`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Final, Literal

import pyarrow as pa
import pyarrow.csv as pcsv
import pyarrow.parquet as pq

from workbench.analysis.config import FEATURE_COLUMNS, DatasetConfig
from workbench.analysis.labels import labels_table, resolve_labels
from workbench.core.config import config_hash
from workbench.core.errors import AnalysisError
from workbench.store import Store, atomic_path, sql_list, sql_string

if TYPE_CHECKING:
    import duckdb

__all__ = ["DATASET_COLUMNS", "DATASET_VERSION", "Dataset", "DatasetFormat", "build_dataset",
           "export_dataset", "frames_for_prediction", "read_labels_view", "resolve_features_hash"]

DATASET_VERSION: Final = 1
"""Changes whenever the dataset's columns or their meaning change (models record it)."""

DatasetFormat = Literal["parquet", "csv", "json"]

_KEYS: Final = ("run_id", "topic", "frame_index", "stamp_ns", "obstacle")
_LABELS: Final = ("terrain", "rock", "valid", "outcome", "outcome_source", "label_source")
_PUSH: Final = ("f_max_n", "f_max_raw_n", "n_events")
DATASET_COLUMNS: Final[tuple[str, ...]] = (*_KEYS, *FEATURE_COLUMNS, "vpp_class", *_LABELS, *_PUSH,
                                           "features_hash", "push_hash")
"""Columns of the dataset, in order."""


@dataclass(frozen=True)
class Dataset:
    """The table (:data:`DATASET_COLUMNS`), the configs it was built with, the runs it holds and the
    runs left out (reason -> run ids: ``invalid``, ``no_target_obstacle``, ``push_not_computed``,
    ``no_push``, ``failed``). ``skipped``: run id -> why, for the ``failed`` runs (a stage raised on
    them)."""

    table: pa.Table
    features_hash: str
    push_hash: str
    run_ids: tuple[str, ...]
    dropped: Mapping[str, tuple[str, ...]]
    labels_view: bool
    skipped: Mapping[str, str] = field(default_factory=dict)

    @property
    def n_rows(self) -> int:
        return int(self.table.num_rows)

    @property
    def n_runs(self) -> int:
        return len(self.run_ids)


def read_labels_view(con: duckdb.DuckDBPyConnection) -> pa.Table | None:
    """The rows of the ``labels`` view when the store has labelling tables, else None."""
    found = con.execute("SELECT count(*) FROM information_schema.tables "
                        "WHERE table_name = 'labels'").fetchall()
    if not found or not found[0][0]:
        return None
    table = con.sql("SELECT * FROM labels").to_arrow_table()
    if "run_id" not in table.column_names:
        raise AnalysisError("the store's 'labels' view has no run_id column; it is not the labelling "
                            "tables' view")
    return table


def resolve_features_hash(con: duckdb.DuckDBPyConnection, wanted: str | None) -> str:
    """The feature config hash to read obstacles from: ``wanted`` if it has rows, else the only one
    in the store, else the one most runs were ingested with."""
    rows = con.execute("SELECT config_hash, count(DISTINCT run_id) AS n FROM obstacles GROUP BY ALL "
                   "ORDER BY n DESC, config_hash").fetchall()
    present = [str(r[0]) for r in rows]
    if wanted is not None:
        if wanted not in present:
            have = ", ".join(present) or "none"
            raise AnalysisError(f"no obstacle features under config {wanted!r} in the store (configs with "
                                f"obstacles: {have})")
        return wanted
    if not present:
        raise AnalysisError("the store has no obstacle features; ingest the bags with features on (not "
                            "--no-features) first")
    if len(present) == 1:
        return present[0]
    ingest = con.execute("SELECT features_config_hash, count(*) AS n FROM runs "
                         "WHERE features_config_hash IS NOT NULL GROUP BY ALL ORDER BY n DESC, 1").fetchall()
    for key, _n in ingest:
        if key in present:
            return str(key)
    raise AnalysisError(f"the store has obstacle features under several configs ({', '.join(present)}); "
                        "pick one with [dataset] features_hash")


def build_dataset(store: Store, config: DatasetConfig | None = None, *, labels: pa.Table | None = None,
                  run_ids: Sequence[str] | None = None, failed: Mapping[str, str] | None = None) -> Dataset:
    """Build the training table from the store (optionally only ``run_ids``).

    ``failed``: run id -> reason of runs an earlier stage failed on; they are left out (``failed``
    in :attr:`Dataset.dropped`, the reasons in :attr:`Dataset.skipped`).

    ``labels``: label rows to use instead of the store's ``labels`` view (same columns); by
    default the view is used when the store has one, and labels are inferred otherwise (see
    :mod:`workbench.analysis.labels`). Raises :class:`AnalysisError` when the store has no runs or
    no obstacle features, or when no run is left.
    """
    import duckdb  # heavy: kept out of 'workbench --help'

    cfg = config or DatasetConfig()
    push_hash = config_hash(cfg.push)
    con = store.connect()
    try:
        runs = con.execute("SELECT run_id, source_path FROM runs ORDER BY run_id").fetchall()
        if run_ids is not None:
            wanted = set(run_ids)
            missing = sorted(wanted - {str(r[0]) for r in runs})
            if missing:
                raise AnalysisError(f"no run {missing[0]!r} in the store at {store.root}")
            runs = [r for r in runs if r[0] in wanted]
        if not runs:
            raise AnalysisError(f"the store at {store.root} has no runs; ingest bags first")
        skipped = {str(r[0]): str((failed or {})[r[0]]) for r in runs if r[0] in (failed or {})}
        runs = [r for r in runs if r[0] not in skipped]
        features_hash = resolve_features_hash(con, cfg.features_hash)
        view = read_labels_view(con) if labels is None else labels
        resolved = resolve_labels([(str(r[0]), str(r[1])) for r in runs], view)
        con.register("run_labels", labels_table(resolved))
        table = _join(con, features_hash, push_hash)
        stats = con.execute(
            "SELECT l.run_id, l.valid, "
            "(SELECT count(*) FROM obstacles o WHERE o.run_id = l.run_id AND o.is_target AND "
            f"o.config_hash = {sql_string(features_hash)}) AS n_target, "
            f"(SELECT count(*) FROM ({_events_sql(push_hash)}) e WHERE e.run_id = l.run_id) "
            "AS n_events "
            "FROM run_labels l ORDER BY l.run_id").fetchall()
    except duckdb.Error as err:
        raise AnalysisError(f"cannot build the dataset from the store at {store.root} ({err})") from err
    finally:
        con.close()
    computed = set(store.run_ids(push_hash))
    dropped: dict[str, list[str]] = {"invalid": [], "no_target_obstacle": [], "push_not_computed": [],
                                     "no_push": [], "failed": sorted(skipped)}
    for run_id, valid, n_target, n_events in stats:
        if not valid:
            dropped["invalid"].append(run_id)
        elif not n_target:
            dropped["no_target_obstacle"].append(run_id)
        elif run_id not in computed:
            dropped["push_not_computed"].append(run_id)
        elif not n_events:
            dropped["no_push"].append(run_id)
    kept = tuple(sorted(set(table.column("run_id").to_pylist())))
    if not kept:
        why = "; ".join(f"{k}: {len(v)}" for k, v in dropped.items() if v)
        raise AnalysisError(f"no run of the store at {store.root} has a valid label, a target obstacle and "
                            f"a push ({why}); compute push events with 'workbench push-events' and check the "
                            "labels")
    return Dataset(table, features_hash, push_hash, kept, {k: tuple(v) for k, v in dropped.items()},
                   view is not None, skipped)


def _events_sql(push_hash: str) -> str:
    """Push events of the config inside each run's labelled window (when it has one)."""
    return ("SELECT e.* FROM push_events e JOIN run_labels l USING (run_id) "
            f"WHERE e.config_hash = {sql_string(push_hash)} "
            "AND (l.window_start_ns IS NULL OR e.peak_ns >= l.window_start_ns) "
            "AND (l.window_end_ns IS NULL OR e.peak_ns <= l.window_end_ns)")


def _join(con: duckdb.DuckDBPyConnection, features_hash: str, push_hash: str) -> pa.Table:
    feats = ", ".join(f"o.{c}" for c in FEATURE_COLUMNS)
    sql = f"""
        WITH ev AS ({_events_sql(push_hash)}),
        agg AS (
            SELECT run_id, max(f_max_n) AS f_max_n, max(f_max_raw_n) AS f_max_raw_n,
                   CAST(count(*) AS INTEGER) AS n_events,
                   CASE WHEN bool_or(outcome_guess = 'moved') THEN 'moved'
                        WHEN bool_or(outcome_guess = 'not_moved') THEN 'not_moved'
                        ELSE 'unknown' END AS outcome_guess
            FROM ev GROUP BY run_id
        ),
        tgt AS (
            SELECT *, row_number() OVER (PARTITION BY run_id, topic, frame_index ORDER BY obstacle) AS k
            FROM obstacles WHERE config_hash = {sql_string(features_hash)} AND is_target
        )
        SELECT o.run_id, o.topic, o.frame_index, o.stamp_ns, o.obstacle, {feats}, o.vpp_class,
               l.terrain, l.rock, l.valid, coalesce(l.outcome, a.outcome_guess) AS outcome,
               CASE WHEN l.outcome IS NOT NULL THEN l.outcome_source ELSE 'push_guess' END AS outcome_source,
               l.label_source, a.f_max_n, a.f_max_raw_n, a.n_events,
               {sql_string(features_hash)} AS features_hash, {sql_string(push_hash)} AS push_hash
        FROM tgt o JOIN agg a USING (run_id) JOIN run_labels l USING (run_id)
        WHERE o.k = 1 AND l.valid
        ORDER BY o.run_id, o.topic, o.frame_index
    """
    return con.sql(sql).to_arrow_table()


def frames_for_prediction(store: Store, run_ids: Sequence[str], features_hash: str) -> pa.Table:
    """Every frame's target obstacle of ``run_ids`` under feature config ``features_hash``: the
    dataset's key and feature columns plus ``vpp_class``, without labels."""
    if not run_ids:
        return pa.table({})
    ids = sql_list(run_ids)
    feats = ", ".join(FEATURE_COLUMNS)
    sql = (f"SELECT run_id, topic, frame_index, stamp_ns, obstacle, {feats}, vpp_class FROM ("
           "SELECT *, row_number() OVER (PARTITION BY run_id, topic, frame_index ORDER BY obstacle) AS k "
           f"FROM obstacles WHERE config_hash = {sql_string(features_hash)} AND is_target "
           f"AND run_id IN ({ids})) "
           "WHERE k = 1 ORDER BY run_id, topic, frame_index")
    return store.query(sql)


def export_dataset(table: pa.Table, fmt: DatasetFormat, out: Path) -> int:
    """Write ``table`` to ``out`` as Parquet, CSV or a JSON array of row objects (NaN as null), atomically.

    Returns the row count.
    """
    out = Path(out)
    if fmt not in ("parquet", "csv", "json"):
        raise AnalysisError(f"unknown dataset format {fmt!r} (formats: parquet, csv, json)")
    if not out.parent.is_dir():
        raise AnalysisError(f"cannot write the dataset to {out}: directory {out.parent} does not exist")
    try:
        with atomic_path(out) as tmp:
            if fmt == "parquet":
                pq.write_table(table, tmp, compression="zstd")
            elif fmt == "csv":
                pcsv.write_csv(table, tmp)
            else:
                rows = [{k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                         for k, v in r.items()} for r in table.to_pylist()]
                tmp.write_text(json.dumps(rows), encoding="utf-8")
    except OSError as err:
        raise AnalysisError(f"cannot write the dataset to {out} ({err.strerror})") from err
    return int(table.num_rows)
