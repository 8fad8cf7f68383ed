"""The report use case: query the store (and an optional model file) into a plain-data
:class:`~workbench.report.ReportContext`, then render it to HTML and/or PDF.

Every section is built on its own: a section whose data is missing (no labels, no model, no push
events, no replays) or that fails to compute says why in its ``missing`` text; the report is
always written. Runs a stage failed on are listed in a note at the top with the reason: those the
model file says its fit left out, runs without the push events or the features the others have,
failed replays, runs a section could not draw, and any the caller hands in.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np
import pyarrow as pa

from workbench.analysis import (
    VIF_COLLINEAR,
    PushabilityModel,
    build_dataset,
    fit_estimator,
    load_model,
    matrices,
    p_pushable,
    predict_normal,
    regression_metrics,
    resolve_features_hash,
    split_indices,
)
from workbench.app.faults import RUN_FAULTS, SkippedRun, fault_reason
from workbench.app.model import ModelSetup
from workbench.core import AnalysisError, UsageError, WorkbenchError, config_from_mapping, config_hash
from workbench.report import DataTable, ReportContext, ReportFiles, ReportFormat, Section, render_report
from workbench.store import Store
from workbench.store.views import sql_string

if TYPE_CHECKING:
    import duckdb

__all__ = ["ReportConfig", "ReportResult", "build_context", "default_report_dir", "make_report"]

_NO_LABELS: Final = "no labels: run `workbench label` (or import a label file) to set terrain and rock"
_NO_PUSH: Final = (
    "no push events: run `workbench push-events` (or `workbench fit`, which computes them) "
    "to measure each run's f_max"
)
_NO_MODEL: Final = "no model: pass --model FILE (fit one with `workbench fit`)"
_NO_FEATURES: Final = "no obstacle features: ingest the bags with features on (not --no-features)"


@dataclass(frozen=True)
class ReportConfig:
    """What the report shows. ``run_ids`` / ``where``: the run selection (all runs when both are
    empty; ``where`` is a SQL condition on ``runs r`` joined with ``labels l``). ``max_traces``: cap
    of the force-trace and replay small multiples; ``trace_points``: samples kept per trace;
    ``delta_n``: the force limit (None: the model's, else 20 N); ``calibration_bins``."""

    run_ids: tuple[str, ...] = ()
    where: str | None = None
    max_traces: int = 12
    trace_points: int = 400
    delta_n: float | None = None
    calibration_bins: int = 10
    title: str = "Pushability campaign report"

    def __post_init__(self) -> None:
        if self.max_traces < 1:
            raise UsageError(f"'max_traces' must be at least 1; got {self.max_traces}")
        if self.trace_points < 10:
            raise UsageError(f"'trace_points' must be at least 10; got {self.trace_points}")
        if self.calibration_bins < 2:
            raise UsageError(f"'calibration_bins' must be at least 2; got {self.calibration_bins}")


@dataclass(frozen=True)
class ReportResult:
    """The context that was rendered and the files written."""

    context: ReportContext
    files: ReportFiles
    seconds: float = 0.0
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def skipped(self) -> tuple[SkippedRun, ...]:
        """The runs the report lists as left out by a stage, with the stage and the reason."""
        return tuple(SkippedRun(run, stage, why) for run, stage, why in self.context.skipped)


def default_report_dir(store_root: Path) -> Path:
    """``reports/<store folder name>/`` (relative to the working directory)."""
    return Path("reports") / (Path(store_root).resolve().name or "store")


def make_report(
    store_root: Path,
    out_dir: Path | None = None,
    *,
    model_path: Path | None = None,
    fmt: ReportFormat = "both",
    config: ReportConfig | None = None,
    skipped: Sequence[SkippedRun] = (),
) -> ReportResult:
    """Build the report context of the store at ``store_root`` and render it under ``out_dir``.

    ``skipped``: runs earlier stages of the caller left out, listed in the report's note with those
    the report finds itself."""
    t0 = time.perf_counter()
    ctx = build_context(store_root, model_path=model_path, config=config, skipped=skipped)
    files = render_report(ctx, out_dir or default_report_dir(store_root), fmt)
    return ReportResult(ctx, files, time.perf_counter() - t0)


# ---------------------------------------------------------------------------------------- context


@dataclass
class _Env:
    """What every section builder gets: the connection (with the ``sel`` table of selected runs),
    the store, the model, the configs in force."""

    con: duckdb.DuckDBPyConnection
    store: Store
    run_ids: tuple[str, ...]
    model: PushabilityModel | None
    model_problem: str | None
    cfg: ReportConfig
    delta_n: float
    push_hash: str | None
    features_hash: str | None
    skipped: dict[tuple[str, str], str] = field(default_factory=dict)

    def skip(self, run_id: str, stage: str, reason: str) -> None:
        """Record that ``stage`` left ``run_id`` out (the first reason per run and stage is kept)."""
        self.skipped.setdefault((run_id, stage), reason)

    def rows(self, sql: str) -> list[dict[str, Any]]:
        result: list[dict[str, Any]] = self.con.sql(sql).to_arrow_table().to_pylist()
        return result


def build_context(
    store_root: Path,
    *,
    model_path: Path | None = None,
    config: ReportConfig | None = None,
    skipped: Sequence[SkippedRun] = (),
) -> ReportContext:
    """Query the store (and the model file) into a :class:`ReportContext`; ``skipped``: runs
    earlier stages left out, shown with those the report finds (see the module docstring)."""
    cfg = config or ReportConfig()
    store = Store.open(Path(store_root), readonly=True)
    model, problem = None, None
    if model_path is not None:
        try:
            model = load_model(Path(model_path))
        except AnalysisError as err:
            problem = f"the model file could not be used: {err}"
    delta = cfg.delta_n if cfg.delta_n is not None else (model.delta_n if model else 20.0)
    con = store.connect()
    try:
        run_ids = _select_runs(con, store, cfg)
        con.register("sel", pa.table({"run_id": pa.array(run_ids, pa.string())}))
        env = _Env(
            con,
            store,
            tuple(run_ids),
            model,
            problem,
            cfg,
            delta,
            _push_hash(con, model),
            _features_hash(con, model),
        )
        totals = env.rows(
            "SELECT count(*) AS n, coalesce(sum(n_frames), 0) AS f FROM runs "
            "WHERE run_id IN (SELECT run_id FROM sel)"
        )[0]
        sections = tuple(_safe(key, builder, env) for key, builder in _BUILDERS.items())
        _find_skipped(env)
    finally:
        con.close()
    selection = (
        "all runs"
        if not cfg.run_ids and not cfg.where
        else "runs " + ", ".join(cfg.run_ids)
        if cfg.run_ids
        else f"runs where {cfg.where}"
    )
    prov = {"store": str(store.root)}
    if model is not None:
        prov.update(
            {
                "model": f"{model_path} (id {model.model_id}, {model.estimator})",
                "feature config": model.features_hash,
                "push config": model.push_hash,
            }
        )
    else:
        prov["feature config"] = env.features_hash or "none"
        prov["push config"] = env.push_hash or "none"
    return ReportContext(
        cfg.title,
        store.root.name,
        selection,
        int(totals["n"]),
        int(totals["f"]),
        time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        delta,
        sections,
        prov,
        _skipped_rows(env, skipped),
    )


def _find_skipped(env: _Env) -> None:
    """Record the selected runs earlier stages left out: the model's fit, runs without the push
    events or features most runs have, failed replays."""
    import duckdb

    selected = set(env.run_ids)
    if env.model is not None:
        for run, why in sorted(env.model.skipped_runs.items()):
            if run in selected:
                env.skip(run, "fit", why)
    fitted = {run for run, stage in env.skipped if stage == "fit"}
    try:
        if env.push_hash is not None:
            done = set(env.store.run_ids(env.push_hash))
            with_force = [r["run_id"] for r in env.rows(
                f"SELECT run_id FROM runs WHERE {_SEL} AND n_wrench > 0 ORDER BY run_id")]
            for run in with_force if done else ():
                if run not in done and run not in fitted:
                    env.skip(run, "push_events", f"no push events under push config {env.push_hash} (the "
                             "detection failed or was not run; see `workbench push-events`)")
        if env.features_hash is not None:
            done = set(env.store.run_ids(env.features_hash))
            for run in env.run_ids if done else ():
                if run not in done:
                    env.skip(run, "features", f"no obstacle features under feature config "
                             f"{env.features_hash} (computing them failed or was not run; see "
                             "`workbench features`)")
        for r in env.rows(f"SELECT run_id, message FROM replays WHERE {_SEL} AND status = 'failed' "
                          "ORDER BY run_id, params_hash"):
            env.skip(str(r["run_id"]), "replay", str(r["message"]))
    except (WorkbenchError, duckdb.Error):
        return  # a store without one of these tables has nothing of that stage to report


def _skipped_rows(env: _Env, extra: Sequence[SkippedRun]) -> tuple[tuple[str, str, str], ...]:
    rows = {(s.run_id, s.stage): s.reason for s in extra}
    for key, why in env.skipped.items():
        rows.setdefault(key, why)
    return tuple((run, stage, why) for (run, stage), why in sorted(rows.items()))


def _select_runs(con: duckdb.DuckDBPyConnection, store: Store, cfg: ReportConfig) -> list[str]:
    import duckdb

    all_ids = [str(r[0]) for r in con.execute("SELECT run_id FROM runs ORDER BY run_id").fetchall()]
    ids = all_ids
    if cfg.run_ids:
        missing = [r for r in cfg.run_ids if r not in set(all_ids)]
        if missing:
            raise UsageError(f"no run {missing[0]!r} in the store at {store.root}")
        ids = [r for r in all_ids if r in set(cfg.run_ids)]
    if cfg.where:
        from workbench.store import check_read_only

        check_read_only(con, f"SELECT 1 WHERE ({cfg.where})")  # a condition, not a way to run statements
        try:
            found = {
                str(r[0])
                for r in con.execute(
                    f"SELECT r.run_id FROM runs r LEFT JOIN labels l USING (run_id) WHERE {cfg.where}"
                ).fetchall()
            }
        except duckdb.Error as err:
            raise UsageError(
                f"--where {cfg.where!r} is not a valid condition on runs r and labels l "
                f"({str(err).splitlines()[0]})"
            ) from err
        ids = [r for r in ids if r in found]
    return ids


def _push_hash(con: duckdb.DuckDBPyConnection, model: PushabilityModel | None) -> str | None:
    if model is not None:
        return model.push_hash
    rows = con.execute(
        "SELECT config_hash, count(DISTINCT run_id) AS n FROM push_events GROUP BY 1 "
        "ORDER BY n DESC, 1 LIMIT 1"
    ).fetchall()
    return str(rows[0][0]) if rows else None


def _features_hash(con: duckdb.DuckDBPyConnection, model: PushabilityModel | None) -> str | None:
    if model is not None:
        return model.features_hash
    try:
        return resolve_features_hash(con, None)
    except AnalysisError:
        return None


def _safe(key: str, builder: Callable[[_Env], Section], env: _Env) -> Section:
    import duckdb

    if not env.run_ids:
        return Section(
            key,
            "Nothing selected: 0 runs.",
            missing="no runs selected: ingest bags with `workbench ingest`, or widen --runs / --where",
        )
    try:
        return builder(env)
    except (WorkbenchError, duckdb.Error, ValueError, ArithmeticError) as err:
        return Section(
            key,
            "This section could not be computed.",
            missing=f"could not compute this section ({type(err).__name__}: {err})",
        )


_SEL: Final = "run_id IN (SELECT run_id FROM sel)"


def _sample_std(values: Sequence[float]) -> float:
    return float(np.std(values, ddof=1)) if len(values) > 1 else math.nan


# ---------------------------------------------------------------------------------------- sections


def _campaign(env: _Env) -> Section:
    by = env.rows(f"""SELECT coalesce(l.terrain, '(unset)') AS terrain, coalesce(l.rock, '(unset)') AS rock,
        count(*) AS n_runs, CAST(sum(r.n_frames) AS BIGINT) AS n_frames
        FROM runs r LEFT JOIN labels l USING (run_id) WHERE r.{_SEL} GROUP BY ALL ORDER BY 1, 2""")
    cov = env.rows(f"""SELECT CASE WHEN l.run_id IS NULL THEN 'unlabelled' WHEN NOT l.valid THEN 'invalid'
        ELSE 'labelled' END AS status, count(*) AS n_runs FROM runs r LEFT JOIN labels l USING (run_id)
        WHERE r.{_SEL} GROUP BY ALL""")
    counts = {r["status"]: r["n_runs"] for r in cov}
    coverage = [{"status": s, "n_runs": int(counts.get(s, 0))} for s in ("labelled", "unlabelled", "invalid")]
    health = env.rows(f"""SELECT health, count(*) AS n_runs, CAST(sum(n_messages_read) AS BIGINT) AS
        n_messages_read, CAST(sum(n_messages_announced) AS BIGINT) AS n_messages_announced,
        count(n_messages_announced) AS n_runs_announcing FROM runs WHERE {_SEL} GROUP BY ALL ORDER BY 1""")
    configs = env.rows(f"""SELECT coalesce(features_config_hash, '(none)') AS features_config_hash,
        count(*) AS n_runs FROM runs WHERE {_SEL} GROUP BY ALL ORDER BY 2 DESC, 1""")
    n_runs = sum(int(r["n_runs"]) for r in by)
    n_frames = sum(int(r["n_frames"] or 0) for r in by)
    damaged = sum(int(r["n_runs"]) for r in health if r["health"] == "damaged")
    read = sum(int(r["n_messages_read"] or 0) for r in health)
    announced = sum(int(r["n_messages_announced"] or 0) for r in health)
    caption = (
        f"{n_runs} runs and {n_frames} point-cloud frames (sum of runs.n_frames). Labels: "
        f"{coverage[0]['n_runs']} labelled, {coverage[1]['n_runs']} unlabelled, "
        f"{coverage[2]['n_runs']} "
        f"invalid. Ingestion: {damaged} damaged file(s); {read} messages read vs {announced} "
        f"announced "
        "(by the runs whose bag announces a count). Feature config in use: "
        f"{env.features_hash or 'none'}."
    )
    return Section(
        "campaign",
        caption,
        (
            DataTable.from_records("runs_by_terrain_rock", ("terrain", "rock", "n_runs", "n_frames"), by),
            DataTable.from_records("label_coverage", ("status", "n_runs"), coverage),
            DataTable.from_records(
                "ingestion_health",
                ("health", "n_runs", "n_messages_read", "n_messages_announced", "n_runs_announcing"),
                health,
            ),
            DataTable.from_records("feature_configs", ("features_config_hash", "n_runs"), configs),
        ),
        facts={"n_damaged": damaged, "n_messages_read": read, "n_messages_announced": announced},
    )


def _run_f_max(env: _Env) -> list[dict[str, Any]]:
    """Each selected run's f_max (max over its push events inside the labelled window) and labels."""
    if env.push_hash is None:
        return []
    return env.rows(f"""SELECT e.run_id, l.terrain, l.rock, coalesce(l.valid, true) AS valid,
        max(e.f_max_n) AS f_max_n FROM push_events e LEFT JOIN labels l USING (run_id)
        WHERE e.{_SEL} AND e.config_hash = {sql_string(env.push_hash)}
          AND (l.window_start_ns IS NULL OR e.peak_ns >= l.window_start_ns)
          AND (l.window_end_ns IS NULL OR e.peak_ns <= l.window_end_ns)
        GROUP BY ALL ORDER BY e.run_id""")


def _has_labels(env: _Env) -> bool:
    return bool(env.rows(f"SELECT count(*) AS n FROM labels WHERE {_SEL}")[0]["n"])


def _force(env: _Env) -> Section:
    runs = _run_f_max(env)
    if not runs:
        return Section("force", "Run f_max by terrain and rock.", missing=_NO_PUSH)
    if not _has_labels(env):
        return Section(
            "force", f"{len(runs)} runs have push events but none has a label.", missing=_NO_LABELS
        )
    used = [r for r in runs if r["valid"] and r["terrain"] is not None and r["rock"] is not None]
    if not used:
        return Section(
            "force",
            f"{len(runs)} runs have push events.",
            missing="no valid run with both terrain and rock labels: run `workbench label`",
        )
    groups: dict[tuple[str, str], list[float]] = {}
    for r in used:
        groups.setdefault((r["terrain"], r["rock"]), []).append(float(r["f_max_n"]))
    stats: list[dict[str, Any]] = [
        {
            "terrain": t,
            "rock": k,
            "n_runs": len(v),
            "mean_f_max_n": float(np.mean(v)),
            "std_f_max_n": _sample_std(v),
        }
        for (t, k), v in sorted(groups.items())
    ]
    n_frames = env.rows(
        "SELECT coalesce(sum(n_frames), 0) AS f FROM runs WHERE run_id IN ("
        + ", ".join(sql_string(r["run_id"]) for r in used)
        + ")"
    )[0]["f"]
    caption = (
        f"Mean and sample standard deviation (n−1; blank for a single run) of each run's peak push "
        f"force f_max (max of its push events, push config {env.push_hash}) over {len(used)} valid "
        f"labelled runs ({n_frames} frames) in {len(stats)} terrain × rock groups; error bars ±1 std, "
        f"n = runs per bar; dashed line: force limit δ = {env.delta_n:g} N. "
        f"{len(runs) - len(used)} run(s) with push events but no valid terrain and rock label are "
        f"left out."
    )
    return Section(
        "force",
        caption,
        (
            DataTable.from_records(
                "force_by_terrain_rock", ("terrain", "rock", "n_runs", "mean_f_max_n", "std_f_max_n"), stats
            ),
            DataTable.from_records("run_f_max", ("run_id", "terrain", "rock", "valid", "f_max_n"), runs),
        ),
        facts={"delta_n": env.delta_n},
    )


def _dependency(env: _Env) -> Section:
    if env.model is None:
        return Section("dependency", "Model coefficients.", missing=env.model_problem or _NO_MODEL)
    coefs: Mapping[str, Mapping[str, Any]] = env.model.metrics.get("coefficients") or {}
    if not coefs:
        return Section(
            "dependency",
            f"Model {env.model.model_id} ({env.model.estimator}).",
            missing=f"the model ({env.model.estimator}) has no linear coefficients; fit a "
            "bayesian_ridge model to see the dependency graph",
        )
    rows = [
        {"feature": name, **{k: c.get(k) for k in ("coef", "std", "coef_original", "std_original", "vif")}}
        for name, c in coefs.items()
    ]
    for r in rows:
        vif = r.get("vif")
        r["collinear"] = isinstance(vif, float) and vif > VIF_COLLINEAR
    collinear = [str(r["feature"]) for r in rows if r["collinear"]]
    m = env.model.metrics
    caption = (
        f"Coefficients of model {env.model.model_id} ({env.model.estimator}), fitted on "
        f"{m.get('n_runs', len(env.model.run_ids))} runs and {m.get('n_rows', '?')} frames: "
        f"standardised "
        "(N per standard deviation of the feature) with ±1 posterior standard deviation; the graph "
        "draws each feature → predicted f_max with width ∝ |coefficient| and colour by sign. "
        f"Intercept {m.get('intercept_n')} N. Original-unit coefficients are in the CSV."
        + (
            f" Hatched bars: collinear features (variance inflation factor > {VIF_COLLINEAR:.0f}: "
            f"{', '.join(collinear)}); the model's predictions stand, but how the effect is shared "
            "among them, and so each one's sign, is not determined by the data."
            if collinear else ""
        )
    )
    return Section(
        "dependency",
        caption,
        (
            DataTable.from_records(
                "coefficients",
                ("feature", "coef", "std", "coef_original", "std_original", "vif", "collinear"),
                rows,
            ),
        ),
    )


def _targets(env: _Env, column: str, key: str) -> list[dict[str, Any]]:
    assert env.features_hash is not None
    return env.rows(f"""WITH t AS (
          SELECT *, row_number() OVER (PARTITION BY run_id, topic, frame_index ORDER BY obstacle) AS k
          FROM obstacles WHERE {_SEL} AND is_target AND config_hash = {sql_string(env.features_hash)})
        SELECT t.run_id, t.frame_index, t.{column} AS value, l.{key} AS grp
        FROM t JOIN labels l USING (run_id) JOIN runs r USING (run_id)
        WHERE t.k = 1 AND l.valid AND l.{key} IS NOT NULL
        ORDER BY l.{key}, r.start_ns, t.run_id, t.topic, t.frame_index""")


def _running_tables(
    rows: list[dict[str, Any]], key: str, value: str, unit: str, order: Sequence[str] | None = None
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(r["grp"], []).append(r)
    names = list(order) if order is not None else sorted(groups)
    running, summary = [], []
    for g in names:
        rr = groups[g]
        v = np.array([math.nan if r["value"] is None else float(r["value"]) for r in rr])
        finite = np.isfinite(v)
        vz = np.where(finite, v, 0.0)
        n = np.cumsum(finite)
        s1, s2 = np.cumsum(vz), np.cumsum(vz * vz)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = s1 / n
            var = (s2 - s1 * s1 / n) / (n - 1)
        std = np.sqrt(np.clip(var, 0.0, None))
        for i, r in enumerate(rr):
            running.append(
                {
                    key: g,
                    "k": i,
                    "run_id": r["run_id"],
                    "frame_index": r["frame_index"],
                    value: float(v[i]),
                    f"running_mean_{unit}": float(mean[i]),
                    f"running_std_{unit}": float(std[i]) if n[i] > 1 else math.nan,
                }
            )
        good = v[finite]
        summary.append(
            {
                key: g,
                "n_runs": len({r["run_id"] for r in rr}),
                "n_frames": len(rr),
                f"mean_{unit}": float(np.mean(good)) if good.size else math.nan,
                f"std_{unit}": _sample_std(good.tolist()),
            }
        )
    return running, summary


def _slope(env: _Env) -> Section:
    if env.features_hash is None:
        return Section("slope", "θ by terrain.", missing=_NO_FEATURES)
    rows = _targets(env, "theta_rad", "terrain")
    if not rows:
        return Section(
            "slope",
            "θ by terrain.",
            missing=_NO_LABELS
            if not _has_labels(env)
            else "no valid run with a terrain label has a target obstacle",
        )
    running, summary = _running_tables(rows, "terrain", "theta_rad", "rad")
    n_runs = len({r["run_id"] for r in rows})
    caption = (
        f"Surface angle θ of the target obstacle's ground (feature config {env.features_hash}) over "
        f"{len(rows)} frames of {n_runs} valid runs, per terrain label; frames in run order (run "
        f"start, "
        "frame index); line: running mean, band: running sample std; dashed: π/2 expected on flat "
        "ground."
    )
    return Section(
        "slope",
        caption,
        (
            DataTable.from_records(
                "theta_summary", ("terrain", "n_runs", "n_frames", "mean_rad", "std_rad"), summary
            ),
            DataTable.from_records(
                "theta_running",
                ("terrain", "k", "run_id", "frame_index", "theta_rad", "running_mean_rad", "running_std_rad"),
                running,
            ),
        ),
    )


def _volume(env: _Env) -> Section:
    if env.features_hash is None:
        return Section("volume", "V by rock.", missing=_NO_FEATURES)
    rows = _targets(env, "volume_m3", "rock")
    if not rows:
        return Section(
            "volume",
            "V by rock.",
            missing=_NO_LABELS
            if not _has_labels(env)
            else "no valid run with a rock label has a target obstacle",
        )
    _, summary = _running_tables(rows, "rock", "volume_m3", "m3")
    order = [str(s["rock"]) for s in sorted(summary, key=lambda s: (s["mean_m3"], s["rock"]))]
    running, summary = _running_tables(rows, "rock", "volume_m3", "m3", order)
    n_runs = len({r["run_id"] for r in rows})
    caption = (
        f"Estimated volume V of the target obstacle over {len(rows)} frames of {n_runs} valid "
        f"runs, per "
        "rock label; frames in run order; line: running mean, band: running sample std. The labels "
        "give "
        "no true rock size, so rocks are ordered by their mean estimated volume."
    )
    return Section(
        "volume",
        caption,
        (
            DataTable.from_records(
                "volume_summary", ("rock", "n_runs", "n_frames", "mean_m3", "std_m3"), summary
            ),
            DataTable.from_records(
                "volume_running",
                ("rock", "k", "run_id", "frame_index", "volume_m3", "running_mean_m3", "running_std_m3"),
                running,
            ),
        ),
    )


def _traces(env: _Env) -> Section:
    have = env.rows(f"SELECT run_id, count(*) AS n FROM wrench WHERE {_SEL} GROUP BY 1 ORDER BY 1")
    if not have:
        return Section(
            "traces",
            "Force traces.",
            missing="no wrench samples in the selected runs: the bags "
            "have no force-torque topic, or it was not selected at ingest",
        )
    with_events = set()
    if env.push_hash is not None:
        with_events = {
            r["run_id"]
            for r in env.rows(
                f"SELECT DISTINCT run_id FROM push_events WHERE {_SEL} AND config_hash = "
                f"{sql_string(env.push_hash)}"
            )
        }
    ordered = sorted(have, key=lambda r: (r["run_id"] not in with_events, r["run_id"]))
    chosen = [r["run_id"] for r in ordered[: env.cfg.max_traces]]
    ids = ", ".join(sql_string(r) for r in chosen)
    data = env.con.sql(f"""SELECT run_id, stamp_ns, sqrt(fx * fx + fy * fy + fz * fz) AS f FROM wrench
        WHERE run_id IN ({ids}) ORDER BY run_id, topic, stamp_ns""").to_arrow_table()
    events = env.rows(f"""SELECT run_id, event, onset_ns, peak_ns, end_ns, f_max_n FROM push_events
        WHERE run_id IN ({ids}) AND config_hash = {sql_string(env.push_hash or "")} ORDER BY run_id, event""")
    run_col = np.asarray(data.column("run_id").to_pylist(), dtype=object)
    stamps = data.column("stamp_ns").to_numpy()
    force = data.column("f").to_numpy()
    trace_rows: list[dict[str, Any]] = []
    event_rows: list[dict[str, Any]] = []
    n_samples = 0
    shown = []
    for run in chosen:
        m = run_col == run
        try:
            runs_traces, runs_events = _run_trace(env, run, stamps[m], force[m], events)
        except RUN_FAULTS as err:
            env.skip(run, "report", f"force trace: {fault_reason(err)}")
            continue
        shown.append(run)
        n_samples += int(np.count_nonzero(m))
        trace_rows += runs_traces
        event_rows += runs_events
    caption = (
        f"Force magnitude |F| = √(fx²+fy²+fz²) of the raw wrench samples (N, untared) of "
        f"{len(shown)} of "
        f"{len(have)} runs with wrench data ({n_samples} samples; at most {env.cfg.trace_points} "
        f"points "
        "drawn per run). Selection rule: runs with push events first, then by run id, capped at "
        f"{env.cfg.max_traces} (--max-traces). Shaded: push window onset→end; dashed: onset; ▼: peak "
        "(f_max in the CSV is the tared peak)."
    )
    return Section(
        "traces",
        caption,
        (
            DataTable.from_records("traces", ("run_id", "t_s", "force_n"), trace_rows),
            DataTable.from_records(
                "events",
                ("run_id", "event", "onset_s", "peak_s", "end_s", "peak_force_n", "f_max_n"),
                event_rows,
            ),
        ),
    )


def _run_trace(
    env: _Env, run: str, t_ns: np.ndarray, f: np.ndarray, events: Sequence[Mapping[str, Any]]
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """One run's trace rows (at most ``trace_points``) and its push events' rows."""
    t0 = int(t_ns[0])
    step = max(1, math.ceil(t_ns.size / env.cfg.trace_points))
    trace_rows = [
        {"run_id": run, "t_s": (int(a) - t0) / 1e9, "force_n": float(b)}
        for a, b in zip(t_ns[::step], f[::step], strict=True)
    ]
    event_rows = []
    for e in (e for e in events if e["run_id"] == run):
        i = int(np.clip(np.searchsorted(t_ns, e["peak_ns"]), 0, t_ns.size - 1))
        event_rows.append(
            {
                "run_id": run,
                "event": e["event"],
                "onset_s": (e["onset_ns"] - t0) / 1e9,
                "peak_s": (e["peak_ns"] - t0) / 1e9,
                "end_s": (e["end_ns"] - t0) / 1e9,
                "peak_force_n": float(f[i]),
                "f_max_n": e["f_max_n"],
            }
        )
    return trace_rows, event_rows


def _quality(env: _Env) -> Section:
    if env.model is None:
        return Section("quality", "Model quality.", missing=env.model_problem or _NO_MODEL)
    model = env.model
    setup = config_from_mapping(ModelSetup, dict(model.config), where="the model file's config")
    if config_hash(setup.dataset.push) != model.push_hash:
        return Section(
            "quality",
            "Model quality.",
            missing="the model's push config does not reproduce its "
            "push hash; refit the model with this workbench",
        )
    fit_cfg = setup.model
    dataset = build_dataset(env.store, setup.dataset, run_ids=env.run_ids)
    data = matrices(dataset.table, fit_cfg.features, fit_cfg.target)
    kept_run = np.asarray(dataset.table.column("run_id").to_pylist(), dtype=object)[data.kept]
    kept_frame = np.asarray(dataset.table.column("frame_index").to_pylist())[data.kept]
    stored: Mapping[str, Mapping[str, Any]] = model.metrics.get("splits") or {}
    pred_rows: list[dict[str, Any]] = []
    metric_rows: list[dict[str, Any]] = []
    conf_rows: list[dict[str, Any]] = []
    cal_rows: list[dict[str, Any]] = []
    notes = []
    delta = env.delta_n
    for split in ("run", "random"):
        if split not in stored:
            notes.append(f"The model file holds no {split} split.")
            continue
        try:
            train, test = split_indices(split, data.groups, fit_cfg.test_size, fit_cfg.seed)
        except AnalysisError as err:
            notes.append(f"The {split} split cannot be recomputed on the selected runs: {err}")
            continue
        held_all = data.censored if data.censored is not None else np.zeros(data.y.size, dtype=bool)
        pipe = fit_estimator(fit_cfg, data.x[train], data.y[train], held_all[train])
        mean, std = predict_normal(pipe, data.x[test])
        y = data.y[test]
        held = held_all[test]
        p = p_pushable(mean, std, delta)
        actual = (y <= delta) & ~held  # a rock that held is not pushable, whatever peak the arm reached
        predicted = p >= model.p_min
        reg = regression_metrics(y, mean, std, held)
        for i, j in enumerate(test):
            pred_rows.append(
                {
                    "split": split,
                    "run_id": kept_run[j],
                    "frame_index": int(kept_frame[j]),
                    "f_max_n": float(y[i]),
                    "f_pred_n": float(mean[i]),
                    "f_std_n": float(std[i]),
                    "lo95_n": float(mean[i] - 1.959963984540054 * std[i]),
                    "hi95_n": float(mean[i] + 1.959963984540054 * std[i]),
                    "residual_n": float(max(y[i] - mean[i], 0.0) if held[i] else y[i] - mean[i]),
                    "p_pushable": float(p[i]),
                    "held": bool(held[i]),
                }
            )
        recomputed = {
            "n_test": float(y.size),
            "rmse": reg["rmse"],
            "mae": reg["mae"],
            "coverage_68": reg["coverage_68"],
            "coverage_95": reg["coverage_95"],
            "accuracy": float(np.mean(actual == predicted)),
        }
        for name, value in recomputed.items():
            file_value = stored[split].get(name)
            metric_rows.append(
                {
                    "split": split,
                    "metric": name,
                    "recomputed": value,
                    "model_file": None if file_value is None else float(file_value),
                }
            )
        for a_name, a in (("pushable", actual), ("not_pushable", ~actual)):
            for p_name, q in (("pushable", predicted), ("not_pushable", ~predicted)):
                conf_rows.append(
                    {"split": split, "actual": a_name, "predicted": p_name, "n": int(np.sum(a & q))}
                )
        edges = np.linspace(0.0, 1.0, env.cfg.calibration_bins + 1)
        which = np.clip(np.digitize(p, edges[1:-1]), 0, env.cfg.calibration_bins - 1)
        for b in range(env.cfg.calibration_bins):
            m = which == b
            cal_rows.append(
                {
                    "split": split,
                    "bin_lo": float(edges[b]),
                    "bin_hi": float(edges[b + 1]),
                    "n": int(m.sum()),
                    "mean_p": float(p[m].mean()) if m.any() else None,
                    "observed_pushable": float(actual[m].mean()) if m.any() else None,
                }
            )
    if not pred_rows:
        return Section(
            "quality", "Model quality.", missing="neither split can be computed: " + " ".join(notes)
        )
    caption = (
        f"Model {model.model_id} ({model.estimator}) refitted on the training side of each split "
        f"of the "
        f"{dataset.n_runs} selected runs with labels and pushes ({data.x.shape[0]} frames; fit "
        f"config seed "
        f"{fit_cfg.seed}, test share {fit_cfg.test_size}) and scored on the test side: predicted vs "
        "actual f_max with 95 % predictive intervals, residuals, the confusion matrix at δ = "
        f"{delta:g} N (pushable: the rock moved and f_max ≤ δ; predicted pushable: P(pushable) ≥ "
        f"{model.p_min:g}) and "
        "the calibration of P(pushable) in equal-width bins. The run split keeps every run on one "
        "side; "
        "the random split shuffles frames (runs leak across). 'model_file' lists the metrics stored "
        "at fit time. A rock that held gives a lower bound of the force it needs (the arm's peak): "
        "its prediction (the force the push needs) errs only when below that bound, and the figure "
        "draws it as an open triangle, at the top edge when it is beyond the axis."
    )
    return Section(
        "quality",
        caption,
        (
            DataTable.from_records("metrics", ("split", "metric", "recomputed", "model_file"), metric_rows),
            DataTable.from_records("confusion", ("split", "actual", "predicted", "n"), conf_rows),
            DataTable.from_records(
                "calibration", ("split", "bin_lo", "bin_hi", "n", "mean_p", "observed_pushable"), cal_rows
            ),
            DataTable.from_records(
                "predictions",
                (
                    "split",
                    "run_id",
                    "frame_index",
                    "f_max_n",
                    "f_pred_n",
                    "f_std_n",
                    "lo95_n",
                    "hi95_n",
                    "residual_n",
                    "p_pushable",
                    "held",
                ),
                pred_rows,
            ),
        ),
        notes=tuple(notes),
        facts={"delta_n": delta},
    )


def _vpp(env: _Env) -> Section:
    if env.features_hash is None:
        return Section("vpp", "VPP classes.", missing=_NO_FEATURES)
    rows = env.rows(f"""WITH t AS (
          SELECT *, row_number() OVER (PARTITION BY run_id, topic, frame_index ORDER BY obstacle) AS k
          FROM obstacles WHERE {_SEL} AND is_target AND config_hash = {sql_string(env.features_hash)})
        SELECT coalesce(l.terrain, '(unset)') AS terrain, coalesce(l.rock, '(unset)') AS rock,
          count(*) FILTER (WHERE vpp_class = 'S') AS S, count(*) FILTER (WHERE vpp_class = 'P') AS P,
          count(*) FILTER (WHERE vpp_class = 'O') AS O, count(DISTINCT t.run_id) AS n_runs
        FROM t LEFT JOIN labels l USING (run_id) WHERE t.k = 1 GROUP BY ALL ORDER BY 1, 2""")
    if not rows:
        return Section("vpp", "VPP classes.", missing="no target obstacle in the selected runs")
    f_max = {r["run_id"]: float(r["f_max_n"]) for r in _run_f_max(env) if r["valid"]}
    per_frame = env.rows(f"""WITH t AS (
          SELECT *, row_number() OVER (PARTITION BY run_id, topic, frame_index ORDER BY obstacle) AS k
          FROM obstacles WHERE {_SEL} AND is_target AND config_hash = {sql_string(env.features_hash)})
        SELECT run_id, vpp_class, count(*) AS n FROM t WHERE k = 1 GROUP BY ALL ORDER BY 1, 2""")
    agree: dict[tuple[str, str], int] = {}
    for r in per_frame:
        if r["run_id"] in f_max:
            decision = "pushable" if f_max[r["run_id"]] <= env.delta_n else "not_pushable"
            agree[(r["vpp_class"], decision)] = agree.get((r["vpp_class"], decision), 0) + int(r["n"])
    agree_rows = [
        {"vpp_class": c, "force_decision": d, "n_frames": agree.get((c, d), 0)}
        for c in ("S", "P", "O")
        for d in ("pushable", "not_pushable")
    ]
    total = sum(agree.values())
    good = (
        agree.get(("S", "not_pushable"), 0)
        + agree.get(("P", "pushable"), 0)
        + agree.get(("O", "pushable"), 0)
    )
    n_frames = sum(int(r["S"]) + int(r["P"]) + int(r["O"]) for r in rows)
    share = f"{good / total:.1%}" if total else "n/a (no run with a push event)"
    caption = (
        f"VPP class of the target obstacle in {n_frames} frames of "
        f"{sum(int(r['n_runs']) for r in rows)} runs "
        f"(feature config {env.features_hash}), per terrain and rock label; agreement with the force "
        f"decision of the run (pushable: f_max ≤ δ = {env.delta_n:g} N) over {total} frames of "
        f"runs with "
        f"a push: {share} (S agrees with not pushable, P and O with pushable)."
    )
    return Section(
        "vpp",
        caption,
        (
            DataTable.from_records("vpp_counts", ("terrain", "rock", "n_runs", "S", "P", "O"), rows),
            DataTable.from_records("vpp_agreement", ("vpp_class", "force_decision", "n_frames"), agree_rows),
        ),
        facts={"agreement": good / total if total else None},
    )


def _replay(env: _Env) -> Section:
    rows = env.rows(f"""SELECT run_id, params_hash, twin_source, status, message, rmse_n, rmse_50ms_n, nrmse,
        peak_error_n, plateau_error_n, lag_s, moved_log, moved_sim, mass_kg, mu FROM replays
        WHERE {_SEL} ORDER BY run_id, params_hash""")
    if not rows:
        return Section(
            "replay",
            "Replay of logged pushes in the MuJoCo twin.",
            missing="no replay results: run `workbench replay` on the store",
        )
    ok = [r for r in rows if r["status"] == "ok"]
    chosen: list[tuple[str, str]] = []
    for r in ok:
        if r["run_id"] not in {c[0] for c in chosen} and len(chosen) < env.cfg.max_traces:
            chosen.append((r["run_id"], r["params_hash"]))
    trace_rows: list[dict[str, Any]] = []
    if chosen:
        cond = " OR ".join(f"(run_id = {sql_string(a)} AND params_hash = {sql_string(b)})" for a, b in chosen)
        data = env.rows(
            f"SELECT run_id, stamp_ns, f_log_n, f_sim_n FROM replay_traces WHERE {cond} "
            "ORDER BY run_id, stamp_ns"
        )
        for run, _ in chosen:
            rr = [d for d in data if d["run_id"] == run]
            if not rr:
                continue
            step = max(1, math.ceil(len(rr) / env.cfg.trace_points))
            t0 = rr[0]["stamp_ns"]
            trace_rows += [
                {
                    "run_id": run,
                    "t_s": (d["stamp_ns"] - t0) / 1e9,
                    "f_log_n": d["f_log_n"],
                    "f_sim_n": d["f_sim_n"],
                }
                for d in rr[::step]
            ]
    rmse = [float(r["rmse_n"]) for r in ok if r["rmse_n"] is not None and math.isfinite(r["rmse_n"])]
    caption = (
        f"{len(rows)} replay(s) of {len({r['run_id'] for r in rows})} runs, {len(ok)} compared "
        f"(status ok); "
        f"median RMSE {float(np.median(rmse)) if rmse else math.nan:.3g} N. Traces: the first "
        f"{len(chosen)} compared runs by run id (cap {env.cfg.max_traces}), tared push-axis force, "
        f"twin "
        "shifted by the fitted lag."
    )
    tables = [DataTable.from_records("replay_metrics", tuple(rows[0]), rows)]
    if trace_rows:
        tables.append(
            DataTable.from_records("replay_traces", ("run_id", "t_s", "f_log_n", "f_sim_n"), trace_rows)
        )
    missing = None if trace_rows else "no replay compared a run (no status ok); see the metrics table"
    if missing:
        return Section("replay", caption, tuple(tables), missing=missing)
    return Section("replay", caption, tuple(tables))


_BUILDERS: Final[Mapping[str, Callable[[_Env], Section]]] = {
    "campaign": _campaign,
    "force": _force,
    "dependency": _dependency,
    "slope": _slope,
    "volume": _volume,
    "traces": _traces,
    "quality": _quality,
    "vpp": _vpp,
    "replay": _replay,
}
