"""The report's queries: the tables each report section is computed from, read from a store
connection on which the selected runs are registered as the table ``sel`` (column ``run_id``).

Every value put into the SQL goes through :func:`~workbench.store.sql_string` /
:func:`~workbench.store.sql_list`; the sections themselves are computed in :mod:`workbench.report`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from workbench.analysis import DEFAULT_FEATURES, PushabilityModel, build_dataset, resolve_features_hash
from workbench.app.model import ModelSetup
from workbench.core import AnalysisError, UsageError, WorkbenchError, config_from_mapping, config_hash
from workbench.report import ClaimsInputs, DependencyInputs, QualityInputs, StageOutputs
from workbench.store import RUN_NAMES_VIEW, Store, sql_list, sql_string

if TYPE_CHECKING:
    import duckdb

__all__ = [
    "band_samples",
    "campaign_rows",
    "claims_inputs",
    "dependency_inputs",
    "ensemble_rows",
    "features_hash",
    "force_samples",
    "has_labels",
    "push_hash",
    "quality_inputs",
    "replay_rows",
    "replay_samples",
    "rock_true_volumes",
    "rows",
    "run_f_max",
    "run_frames",
    "run_names",
    "run_outcomes",
    "run_totals",
    "runs_with_events",
    "select_runs",
    "stage_outputs",
    "target_rows",
    "trace_events",
    "vpp_per_run",
    "vpp_rows",
    "wrench_runs",
]

Rows = list[dict[str, Any]]

SEL: Final = "run_id IN (SELECT run_id FROM sel)"
"""The condition that keeps the selected runs."""

_TARGETS: Final = f"""WITH t AS (
      SELECT *, row_number() OVER (PARTITION BY run_id, topic, frame_index ORDER BY obstacle) AS k
      FROM obstacles WHERE {SEL} AND is_target AND config_hash = {{features_hash}})"""
"""The selected runs' target obstacle rows (``k = 1``: the first target of a frame) under a config."""

_TARGET_COLUMNS: Final = {"theta_rad", "volume_m3"}
_LABEL_KEYS: Final = {"terrain", "rock"}


def rows(con: duckdb.DuckDBPyConnection, sql: str) -> Rows:
    """The result of ``sql`` as a list of dicts."""
    result: Rows = con.sql(sql).to_arrow_table().to_pylist()
    return result


def select_runs(
    con: duckdb.DuckDBPyConnection, store: Store, run_ids: Sequence[str], where: str | None
) -> list[str]:
    """The run ids of the store (sorted) among ``run_ids`` (all when empty) whose runs row and labels
    meet the SQL condition ``where`` (on ``runs r`` joined with ``labels l``; None: all).

    ``run_ids`` are names of runs: ids, id prefixes, bag names or paths (see
    :meth:`~workbench.store.Store.resolve_runs`); one that matches no run or several raises."""
    import duckdb

    all_ids = [str(r[0]) for r in con.execute("SELECT run_id FROM runs ORDER BY run_id").fetchall()]
    ids = all_ids
    if run_ids:
        wanted = set(store.resolve_runs(run_ids))
        ids = [r for r in all_ids if r in wanted]
    if where:
        from workbench.store import check_read_only

        check_read_only(con, f"SELECT 1 WHERE ({where})")  # a condition, not a way to run statements
        try:
            found = {
                str(r[0])
                for r in con.execute(
                    f"SELECT r.run_id FROM runs r LEFT JOIN labels l USING (run_id) WHERE {where}"
                ).fetchall()
            }
        except duckdb.Error as err:
            raise UsageError(
                f"--where {where!r} is not a valid condition on runs r and labels l "
                f"({str(err).splitlines()[0]})"
            ) from err
        ids = [r for r in ids if r in found]
    return ids


def run_names(con: duckdb.DuckDBPyConnection, run_ids: Sequence[str]) -> dict[str, str]:
    """Run id -> bag name (the ``run_names`` view's ``name``) of each of ``run_ids`` in the store."""
    found = rows(con, f"SELECT run_id, name FROM {RUN_NAMES_VIEW} WHERE run_id IN ({sql_list(run_ids)})")
    return {str(r["run_id"]): str(r["name"]) for r in found}


def push_hash(con: duckdb.DuckDBPyConnection, model: PushabilityModel | None) -> str | None:
    """The model's push config, else the one most runs have push events under (None: no events)."""
    if model is not None:
        return model.push_hash
    found = con.execute(
        "SELECT config_hash, count(DISTINCT run_id) AS n FROM push_events GROUP BY 1 "
        "ORDER BY n DESC, 1 LIMIT 1"
    ).fetchall()
    return str(found[0][0]) if found else None


def features_hash(con: duckdb.DuckDBPyConnection, model: PushabilityModel | None) -> str | None:
    """The model's feature config, else the store's (None: no features)."""
    if model is not None:
        return model.features_hash
    try:
        return resolve_features_hash(con, None)
    except AnalysisError:
        return None


def run_totals(con: duckdb.DuckDBPyConnection) -> tuple[int, int]:
    """Selected runs and the sum of their ``n_frames``."""
    total = rows(con, f"SELECT count(*) AS n, coalesce(sum(n_frames), 0) AS f FROM runs WHERE {SEL}")[0]
    return int(total["n"]), int(total["f"])


def campaign_rows(con: duckdb.DuckDBPyConnection) -> tuple[Rows, Rows, Rows, Rows]:
    """The campaign section's tables (see :func:`~workbench.report.campaign_section`)."""
    by = rows(con, f"""SELECT coalesce(l.terrain, '(unset)') AS terrain, coalesce(l.rock, '(unset)') AS rock,
        count(*) AS n_runs, CAST(sum(r.n_frames) AS BIGINT) AS n_frames
        FROM runs r LEFT JOIN labels l USING (run_id) WHERE r.{SEL} GROUP BY ALL ORDER BY 1, 2""")
    status = rows(con, f"""SELECT CASE WHEN l.run_id IS NULL THEN 'unlabelled' WHEN NOT l.valid THEN 'invalid'
        ELSE 'labelled' END AS status, count(*) AS n_runs FROM runs r LEFT JOIN labels l USING (run_id)
        WHERE r.{SEL} GROUP BY ALL""")
    health = rows(con, f"""SELECT health, count(*) AS n_runs, CAST(sum(n_messages_read) AS BIGINT) AS
        n_messages_read, CAST(sum(n_messages_announced) AS BIGINT) AS n_messages_announced,
        count(n_messages_announced) AS n_runs_announcing FROM runs WHERE {SEL} GROUP BY ALL ORDER BY 1""")
    configs = rows(con, f"""SELECT coalesce(features_config_hash, '(none)') AS features_config_hash,
        count(*) AS n_runs FROM runs WHERE {SEL} GROUP BY ALL ORDER BY 2 DESC, 1""")
    return by, status, health, configs


def run_f_max(con: duckdb.DuckDBPyConnection, push: str | None) -> Rows:
    """Each selected run's f_max (max over its push events under ``push`` inside the labelled
    window), bag name and labels: ``run_id``, ``name``, ``terrain``, ``rock``, ``valid``,
    ``outcome``, ``f_max_n``."""
    if push is None:
        return []
    return rows(con, f"""SELECT e.run_id, n.name, l.terrain, l.rock, coalesce(l.valid, true) AS valid,
        l.outcome, max(e.f_max_n) AS f_max_n FROM push_events e LEFT JOIN labels l USING (run_id)
        LEFT JOIN {RUN_NAMES_VIEW} n USING (run_id)
        WHERE e.{SEL} AND e.config_hash = {sql_string(push)}
          AND (l.window_start_ns IS NULL OR e.peak_ns >= l.window_start_ns)
          AND (l.window_end_ns IS NULL OR e.peak_ns <= l.window_end_ns)
        GROUP BY ALL ORDER BY e.run_id""")


def has_labels(con: duckdb.DuckDBPyConnection) -> bool:
    """Whether any selected run has a label."""
    return bool(rows(con, f"SELECT count(*) AS n FROM labels WHERE {SEL}")[0]["n"])


def run_frames(con: duckdb.DuckDBPyConnection) -> dict[str, int | None]:
    """Selected run id -> ``runs.n_frames``."""
    found = rows(con, f"SELECT run_id, n_frames FROM runs WHERE {SEL}")
    return {str(r["run_id"]): r["n_frames"] for r in found}


def target_rows(con: duckdb.DuckDBPyConnection, features: str, column: str, key: str) -> Rows:
    """The target obstacle's ``column`` (``value``) and the run's label ``key`` (``grp``) per frame of
    the valid selected runs with that label, in run order (start, then run id, topic, frame)."""
    if column not in _TARGET_COLUMNS or key not in _LABEL_KEYS:
        raise ValueError(f"no target column {column!r} or label {key!r}")
    return rows(con, _TARGETS.format(features_hash=sql_string(features)) + f"""
        SELECT t.run_id, t.frame_index, t.{column} AS value, l.{key} AS grp
        FROM t JOIN labels l USING (run_id) JOIN runs r USING (run_id)
        WHERE t.k = 1 AND l.valid AND l.{key} IS NOT NULL
        ORDER BY l.{key}, r.start_ns, t.run_id, t.topic, t.frame_index""")


def _truth(source_path: str) -> dict[str, Any] | None:
    """The simulator's truth sidecar (``<name>.truth.json`` beside the bag) of a run's source as a
    dict; None when there is none or it cannot be read (field data has none)."""
    import json
    from pathlib import Path

    from workbench.analysis import truth_sidecar
    from workbench.sim import truth_path

    source = Path(source_path)
    path = truth_sidecar(source_path) or truth_path(source.parent, source.name.split(".")[0])
    try:
        doc = json.loads(path.read_text("utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def rock_true_volumes(con: duckdb.DuckDBPyConnection) -> dict[str, float]:
    """Rock label -> its true volume (m³, the median over its runs) from the simulator's truth
    sidecars (``<name>.truth.json`` beside each bag) of the valid selected runs with a rock label;
    rocks without any readable sidecar are left out (field data has none)."""
    found: dict[str, list[float]] = {}
    for r in rows(con, f"""SELECT r.source_path, l.rock FROM runs r JOIN labels l USING (run_id)
            WHERE r.{SEL} AND l.valid AND l.rock IS NOT NULL ORDER BY r.run_id"""):
        truth = _truth(str(r["source_path"]))
        try:
            volume = float(truth["volume_m3"]) if truth is not None else math.nan
        except (ValueError, TypeError, KeyError):
            continue
        if np.isfinite(volume) and volume > 0:
            found.setdefault(str(r["rock"]), []).append(volume)
    return {rock: float(np.median(v)) for rock, v in found.items()}


_OUTCOMES: Final = ("moved", "not_moved")


def run_outcomes(con: duckdb.DuckDBPyConnection, push: str | None) -> Rows:
    """Each selected run's true outcome, as the dataset resolves it: the outcome label (the demo
    imports it from the simulator's truth), else the simulator's truth sidecar beside the bag, else
    the push detector's guess under ``push`` (``moved`` when any push looked moved, ``not_moved``
    when one was held at the limit). Rows: ``run_id``, ``name``, ``terrain``, ``rock``, ``valid``,
    ``outcome`` (``moved``, ``not_moved`` or None), ``outcome_source`` (``labels``, ``truth``,
    ``push_guess`` or None), ``label_author`` (who set the label), ``f_max_n`` (None without a
    push under ``push``), in run order."""
    push_sql = sql_string(push or "")
    found = rows(con, f"""WITH g AS (
            SELECT e.run_id, max(e.f_max_n) AS f_max_n,
                   CASE WHEN bool_or(e.outcome_guess = 'moved') THEN 'moved'
                        WHEN bool_or(e.outcome_guess = 'not_moved') THEN 'not_moved' END AS guess
            FROM push_events e LEFT JOIN labels l USING (run_id)
            WHERE e.{SEL} AND e.config_hash = {push_sql}
              AND (l.window_start_ns IS NULL OR e.peak_ns >= l.window_start_ns)
              AND (l.window_end_ns IS NULL OR e.peak_ns <= l.window_end_ns)
            GROUP BY e.run_id)
        SELECT r.run_id, n.name, r.source_path, l.terrain, l.rock, coalesce(l.valid, true) AS valid,
               l.outcome AS label_outcome, l.author AS label_author, g.guess, g.f_max_n
        FROM runs r LEFT JOIN labels l USING (run_id) LEFT JOIN {RUN_NAMES_VIEW} n USING (run_id)
        LEFT JOIN g USING (run_id) WHERE r.{SEL} ORDER BY r.run_id""")
    out: Rows = []
    for r in found:
        outcome, source = None, None
        if r["label_outcome"] in _OUTCOMES:
            outcome, source = r["label_outcome"], "labels"
        else:
            truth = _truth(str(r["source_path"]))
            moved = truth.get("moved") if truth is not None else None
            if isinstance(moved, bool):
                outcome, source = ("moved" if moved else "not_moved"), "truth"
            elif r["guess"] in _OUTCOMES:
                outcome, source = r["guess"], "push_guess"
        out.append({"run_id": r["run_id"], "name": r["name"], "terrain": r["terrain"], "rock": r["rock"],
                    "valid": bool(r["valid"]), "outcome": outcome, "outcome_source": source,
                    "label_author": r["label_author"] if source == "labels" else None,
                    "f_max_n": r["f_max_n"]})
    return out


def vpp_rows(con: duckdb.DuckDBPyConnection, features: str) -> Rows:
    """Target frames per VPP class, terrain and rock (see :func:`~workbench.report.vpp_section`)."""
    return rows(con, _TARGETS.format(features_hash=sql_string(features)) + """
        SELECT coalesce(l.terrain, '(unset)') AS terrain, coalesce(l.rock, '(unset)') AS rock,
          count(*) FILTER (WHERE vpp_class = 'S') AS S, count(*) FILTER (WHERE vpp_class = 'P') AS P,
          count(*) FILTER (WHERE vpp_class = 'O') AS O, count(DISTINCT t.run_id) AS n_runs
        FROM t LEFT JOIN labels l USING (run_id) WHERE t.k = 1 GROUP BY ALL ORDER BY 1, 2""")


def vpp_per_run(con: duckdb.DuckDBPyConnection, features: str) -> Rows:
    """Target frames per run and VPP class: ``run_id``, ``vpp_class``, ``n``."""
    return rows(con, _TARGETS.format(features_hash=sql_string(features)) + """
        SELECT run_id, vpp_class, count(*) AS n FROM t WHERE k = 1 GROUP BY ALL ORDER BY 1, 2""")


def wrench_runs(con: duckdb.DuckDBPyConnection) -> list[str]:
    """The selected runs with wrench samples, by run id."""
    found = rows(con, f"SELECT DISTINCT run_id FROM wrench WHERE {SEL} ORDER BY 1")
    return [str(r["run_id"]) for r in found]


def runs_with_events(con: duckdb.DuckDBPyConnection, push: str | None) -> set[str]:
    """The selected runs with push events under ``push``."""
    if push is None:
        return set()
    found = rows(
        con, f"SELECT DISTINCT run_id FROM push_events WHERE {SEL} AND config_hash = {sql_string(push)}"
    )
    return {str(r["run_id"]) for r in found}


def force_samples(
    con: duckdb.DuckDBPyConnection, run_ids: Sequence[str]
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Run id -> the stamps (ns) and force magnitudes |F| (N) of its wrench samples, by topic and
    time, for each of ``run_ids``."""
    data = con.sql(f"""SELECT run_id, stamp_ns, sqrt(fx * fx + fy * fy + fz * fz) AS f FROM wrench
        WHERE run_id IN ({sql_list(run_ids)}) ORDER BY run_id, topic, stamp_ns""").to_arrow_table()
    run_col = np.asarray(data.column("run_id").to_pylist(), dtype=object)
    stamps = data.column("stamp_ns").to_numpy()
    force = data.column("f").to_numpy()
    return {run: (stamps[run_col == run], force[run_col == run]) for run in run_ids}


def trace_events(con: duckdb.DuckDBPyConnection, run_ids: Sequence[str], push: str | None) -> Rows:
    """The push events under ``push`` of ``run_ids``, by run and event."""
    return rows(con, f"""SELECT run_id, event, onset_ns, peak_ns, end_ns, f_max_n FROM push_events
        WHERE run_id IN ({sql_list(run_ids)}) AND config_hash = {sql_string(push or "")}
        ORDER BY run_id, event""")


def replay_rows(con: duckdb.DuckDBPyConnection) -> Rows:
    """The selected runs' replays, by run and parameters."""
    return rows(con, f"""SELECT run_id, params_hash, twin_source, status, message, rmse_n, rmse_50ms_n, nrmse,
        peak_error_n, plateau_error_n, lag_s, moved_log, moved_sim, mass_kg, mu FROM replays
        WHERE {SEL} ORDER BY run_id, params_hash""")


def replay_samples(con: duckdb.DuckDBPyConnection, chosen: Sequence[tuple[str, str]]) -> dict[str, Rows]:
    """Run id -> the samples (``stamp_ns``, ``f_log_n``, ``f_sim_n``, in time order) of its chosen
    replay ``(run_id, params_hash)``."""
    if not chosen:
        return {}
    cond = " OR ".join(f"(run_id = {sql_string(a)} AND params_hash = {sql_string(b)})" for a, b in chosen)
    found: dict[str, Rows] = {}
    for r in rows(con, f"SELECT run_id, stamp_ns, f_log_n, f_sim_n FROM replay_traces WHERE {cond} "
                       "ORDER BY run_id, stamp_ns"):
        found.setdefault(str(r["run_id"]), []).append(r)
    return found


def quality_inputs(store: Store, model: PushabilityModel, run_ids: Sequence[str]) -> QualityInputs | None:
    """The model's fit config and its dataset rebuilt on ``run_ids``; None when the model's push
    config does not reproduce its push hash (a model of another workbench)."""
    setup = config_from_mapping(ModelSetup, dict(model.config), where="the model file's config")
    if config_hash(setup.dataset.push) != model.push_hash:
        return None
    dataset = build_dataset(store, setup.dataset, run_ids=tuple(run_ids))
    return QualityInputs(setup.model, dataset.table, dataset.n_runs)


def claims_inputs(
    con: duckdb.DuckDBPyConnection, store: Store, model: PushabilityModel | None, run_ids: Sequence[str],
    features: str | None, runs: Rows,
) -> ClaimsInputs:
    """What the claims section tests (see :class:`~workbench.report.ClaimsInputs`): the target
    obstacle's θ by terrain and volume by rock under ``features``, the rocks' true volumes, ``runs``
    (each run's f_max and true outcome: :func:`run_outcomes`), and the dataset the models are refitted on: the
    model's (its dataset and fit configs; a model other than ``censored_bayes`` gives way to the
    default model on the default features), else the default configs'. When the dataset cannot be
    built, ``model_problem`` says why."""
    import dataclasses

    theta = target_rows(con, features, "theta_rad", "terrain") if features is not None else []
    volume = target_rows(con, features, "volume_m3", "rock") if features is not None else []
    truth = rock_true_volumes(con) if volume else {}
    setup = ModelSetup()
    if model is not None:
        setup = config_from_mapping(ModelSetup, dict(model.config), where="the model file's config")
        if config_hash(setup.dataset.push) != model.push_hash:
            return ClaimsInputs(theta, volume, truth, runs, None, "the model's push config does not "
                                "reproduce its push hash; refit the model with this workbench")
    fit = setup.model
    if fit.estimator != "censored_bayes":
        fit = dataclasses.replace(fit, estimator="censored_bayes", features=DEFAULT_FEATURES)
    try:
        dataset = build_dataset(store, setup.dataset, run_ids=tuple(run_ids))
    except AnalysisError as err:
        return ClaimsInputs(theta, volume, truth, runs, None, f"no dataset to fit the models on ({err})")
    return ClaimsInputs(theta, volume, truth, runs, QualityInputs(fit, dataset.table, dataset.n_runs))


def stage_outputs(
    con: duckdb.DuckDBPyConnection, store: Store, model: PushabilityModel | None, push: str | None,
    features: str | None,
) -> StageOutputs:
    """What the stages after ingest left for the selected runs (see
    :class:`~workbench.report.StageOutputs`): what could be read before a missing table stops it."""
    import duckdb

    found: dict[str, Any] = {"fit_skipped": dict(model.skipped_runs) if model is not None else {},
                             "push_hash": push, "features_hash": features}
    try:
        if push is not None:
            found["push_done"] = set(store.run_ids(push))
            found["with_force"] = [str(r["run_id"]) for r in rows(
                con, f"SELECT run_id FROM runs WHERE {SEL} AND n_wrench > 0 ORDER BY run_id")]
        if features is not None:
            found["features_done"] = set(store.run_ids(features))
        found["failed_replays"] = [(str(r["run_id"]), str(r["message"])) for r in rows(
            con, f"SELECT run_id, message FROM replays WHERE {SEL} AND status = 'failed' "
                 "ORDER BY run_id, params_hash")]
    except (WorkbenchError, duckdb.Error):
        pass  # a store without one of these tables has nothing of that stage (or later ones) to report
    return StageOutputs(**found)


def dependency_inputs(
    con: duckdb.DuckDBPyConnection, store: Store, model: PushabilityModel, run_ids: Sequence[str]
) -> DependencyInputs | None:
    """The model's dataset (as :func:`quality_inputs` rebuilds it) on the selected ``run_ids`` and
    the model's training runs that are in the store (the effects' range comes from these), with the
    selected runs' bag names; None when the model's push config does not reproduce its push hash."""
    in_store = {str(r[0]) for r in con.execute("SELECT run_id FROM runs").fetchall()}
    ids = sorted(set(run_ids) | (set(model.run_ids) & in_store))
    inputs = quality_inputs(store, model, ids)
    if inputs is None:
        return None
    return DependencyInputs(inputs.table, tuple(run_ids), run_names(con, run_ids))


def ensemble_rows(con: duckdb.DuckDBPyConnection) -> Rows:
    """The selected runs' ensemble replays (``ensemble_k`` not null), by run and parameters."""
    return rows(con, f"""SELECT run_id, params_hash, status, ensemble_k, band_coverage, band_width_n, p_moved,
        peak_crps_n, plateau_crps_n, nrmse_50ms, moved_log, moved_sim FROM replays
        WHERE {SEL} AND ensemble_k IS NOT NULL ORDER BY run_id, params_hash""")


def band_samples(con: duckdb.DuckDBPyConnection, chosen: Sequence[tuple[str, str]]) -> dict[str, Rows]:
    """Run id -> the band samples (``stamp_ns``, ``f_log_n``, ``f_q05_n``, ``f_q50_n``, ``f_q95_n``, in
    time order) of its chosen ensemble replay ``(run_id, params_hash)``."""
    if not chosen:
        return {}
    cond = " OR ".join(f"(run_id = {sql_string(a)} AND params_hash = {sql_string(b)})" for a, b in chosen)
    found: dict[str, Rows] = {}
    for r in rows(con, f"SELECT run_id, stamp_ns, f_log_n, f_q05_n, f_q50_n, f_q95_n FROM replay_traces "
                       f"WHERE ({cond}) AND f_q50_n IS NOT NULL ORDER BY run_id, stamp_ns"):
        found.setdefault(str(r["run_id"]), []).append(r)
    return found
