"""The report use case: select runs, read the tables each section needs (queries in
:mod:`workbench.app.reportdata`), compute the sections (:mod:`workbench.report`) into a plain-data
:class:`~workbench.report.ReportContext`, then render it to HTML and/or PDF.

Every section is built on its own: a section whose data is missing (no labels, no model, no push
events, no replays) or that fails to compute says why in its ``missing`` text; the report is
always written. Runs a stage failed on are listed in a note at the top with the reason: those the
model file says its fit left out, runs without the push events or the features the others have,
failed replays, runs a section could not draw, and any the caller hands in.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np
import pyarrow as pa

from workbench.analysis import PushabilityModel
from workbench.app import reportdata as data
from workbench.app.faults import RUN_FAULTS, SkippedRun, fault_reason
from workbench.app.model import resolve_model
from workbench.core import AnalysisError, UsageError, WorkbenchError
from workbench.core.progress import task
from workbench.report import (
    ReportContext,
    ReportFiles,
    ReportFormat,
    RunTrace,
    Section,
    SkipKey,
    campaign_section,
    choose_band_runs,
    choose_replays,
    choose_trace_runs,
    claims_section,
    dependency_section,
    empty_section,
    failed_section,
    find_skipped,
    force_section,
    generalisation_section,
    merge_skipped,
    quality_section,
    render_report,
    replay_section,
    run_trace,
    slope_section,
    traces_section,
    volume_section,
    vpp_section,
)
from workbench.store import Store

if TYPE_CHECKING:
    import duckdb

__all__ = ["ReportConfig", "ReportResult", "build_context", "default_report_dir", "make_report"]


@dataclass(frozen=True)
class ReportConfig:
    """What the report shows. ``run_ids`` / ``where``: the run selection (all runs when both are
    empty; ``where`` is a SQL condition on ``runs r`` joined with ``labels l``). ``max_traces``: cap
    of the force-trace and replay small multiples; ``trace_points``: samples kept per trace;
    ``delta_n``: the force limit (None: the model's, else 20 N); ``calibration_bins``: equal-width
    bins of the P(pushable) calibration, neighbours merged until each holds ``calibration_min_n``
    frames."""

    run_ids: tuple[str, ...] = ()
    where: str | None = None
    max_traces: int = 12
    trace_points: int = 400
    delta_n: float | None = None
    calibration_bins: int = 10
    calibration_min_n: int = 20
    title: str = "Pushability campaign report"

    def __post_init__(self) -> None:
        if self.max_traces < 1:
            raise UsageError(f"'max_traces' must be at least 1; got {self.max_traces}")
        if self.trace_points < 10:
            raise UsageError(f"'trace_points' must be at least 10; got {self.trace_points}")
        if self.calibration_bins < 2:
            raise UsageError(f"'calibration_bins' must be at least 2; got {self.calibration_bins}")
        if self.calibration_min_n < 1:
            raise UsageError(f"'calibration_min_n' must be at least 1; got {self.calibration_min_n}")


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
    model_path: Path | str | None = None,
    fmt: ReportFormat = "both",
    config: ReportConfig | None = None,
    skipped: Sequence[SkippedRun] = (),
) -> ReportResult:
    """Build the report context of the store at ``store_root`` and render it under ``out_dir``.

    ``skipped``: runs earlier stages of the caller left out, listed in the report's note with those
    the report finds itself. ``model_path``: see :func:`build_context`."""
    t0 = time.perf_counter()
    ctx = build_context(store_root, model_path=model_path, config=config, skipped=skipped)
    files = render_report(ctx, out_dir or default_report_dir(store_root), fmt)
    return ReportResult(ctx, files, time.perf_counter() - t0)


# ---------------------------------------------------------------------------------------- context


@dataclass
class _Env:
    """What every section gets: the connection (with the ``sel`` table of selected runs), the store,
    the model, the configs in force, and the runs the sections left out."""

    con: duckdb.DuckDBPyConnection
    store: Store
    run_ids: tuple[str, ...]
    model: PushabilityModel | None
    model_problem: str | None
    cfg: ReportConfig
    delta_n: float
    push_hash: str | None
    features_hash: str | None
    skipped: dict[SkipKey, str] = field(default_factory=dict)
    _f_max: list[dict[str, Any]] | None = None
    _outcomes: list[dict[str, Any]] | None = None

    def skip(self, run_id: str, stage: str, reason: str) -> None:
        """Record that ``stage`` left ``run_id`` out (the first reason per run and stage is kept)."""
        self.skipped.setdefault((run_id, stage), reason)

    def run_f_max(self) -> list[dict[str, Any]]:
        """Each selected run's f_max and labels (read once)."""
        if self._f_max is None:
            self._f_max = data.run_f_max(self.con, self.push_hash)
        return self._f_max

    def run_outcomes(self) -> list[dict[str, Any]]:
        """Each selected run's true outcome and f_max (read once: the VPP and claims sections use it)."""
        if self._outcomes is None:
            self._outcomes = data.run_outcomes(self.con, self.push_hash)
        return self._outcomes


def build_context(
    store_root: Path,
    *,
    model_path: Path | str | None = None,
    config: ReportConfig | None = None,
    skipped: Sequence[SkippedRun] = (),
) -> ReportContext:
    """Query the store (and the model file) into a :class:`ReportContext`; ``skipped``: runs
    earlier stages left out, shown with those the report finds (see the module docstring).
    ``model_path``: a model file, or the id (a unique id prefix) of a model in the store's registry;
    None: the store's latest model, if it has one (see :func:`workbench.app.model.resolve_model`)."""
    cfg = config or ReportConfig()
    store = Store.open(Path(store_root), readonly=True)
    model, problem = None, None
    if model_path is not None or store.models.latest() is not None:
        try:
            model, model_path = resolve_model(store.root, model_path)
        except AnalysisError as err:
            problem = f"the model file could not be used: {err}"
    delta = cfg.delta_n if cfg.delta_n is not None else (model.delta_n if model else 20.0)
    con = store.connect()
    try:
        run_ids = data.select_runs(con, store, cfg.run_ids, cfg.where)
        con.register("sel", pa.table({"run_id": pa.array(run_ids, pa.string())}))
        env = _Env(con, store, tuple(run_ids), model, problem, cfg, delta,
                   data.push_hash(con, model), data.features_hash(con, model))
        n_runs, n_frames = data.run_totals(con)
        sections = _sections(env)
        stages = data.stage_outputs(con, store, model, env.push_hash, env.features_hash)
        found = find_skipped(env.run_ids, stages)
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
    given = [(s.run_id, s.stage, s.reason) for s in skipped]
    return ReportContext(
        cfg.title,
        store.root.name,
        selection,
        n_runs,
        n_frames,
        time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        delta,
        sections,
        prov,
        merge_skipped(given, env.skipped, found),
    )


def _sections(env: _Env) -> tuple[Section, ...]:
    """Every section of the report, in order (the progress listener hears each as it is built)."""
    built = []
    with task("report", len(_BUILDERS)) as advance:
        for key, builder in _BUILDERS.items():
            t0 = time.perf_counter()
            section = _safe(key, builder, env)
            built.append(section)
            advance(f"{section.number}. {section.title} ({time.perf_counter() - t0:.1f} s)")
    return tuple(built)


def _safe(key: str, builder: Callable[[_Env], Section], env: _Env) -> Section:
    import duckdb

    if not env.run_ids:
        return empty_section(key)
    try:
        return builder(env)
    except (WorkbenchError, duckdb.Error, ValueError, ArithmeticError) as err:
        return failed_section(key, err)


# ---------------------------------------------------------------------------------------- sections


def _campaign(env: _Env) -> Section:
    return campaign_section(*data.campaign_rows(env.con), env.features_hash)


def _force(env: _Env) -> Section:
    runs = env.run_f_max()
    labelled = bool(runs) and data.has_labels(env.con)
    frames = data.run_frames(env.con) if labelled else {}
    return force_section(runs, labelled, frames, env.push_hash, env.delta_n)


def _dependency(env: _Env) -> Section:
    if env.model is None:
        return dependency_section(None, env.model_problem)
    problem = None
    try:
        inputs = data.dependency_inputs(env.con, env.store, env.model, env.run_ids)
    except AnalysisError as err:
        inputs, problem = None, f"the model's dataset could not be rebuilt on the selected runs ({err})"
    if inputs is None and problem is None:
        problem = "the model's push config does not reproduce its push hash; refit it with this workbench"
    return dependency_section(env.model, env.model_problem, inputs, delta_n=env.delta_n,
                              inputs_problem=problem)


def _perception(env: _Env, column: str, key: str) -> tuple[list[dict[str, Any]], bool]:
    """The target rows of ``column`` by label ``key``, and (when there are none) whether any
    selected run has a label."""
    if env.features_hash is None:
        return [], False
    rows = data.target_rows(env.con, env.features_hash, column, key)
    return rows, bool(rows) or data.has_labels(env.con)


def _slope(env: _Env) -> Section:
    return slope_section(*_perception(env, "theta_rad", "terrain"), env.features_hash)


def _volume(env: _Env) -> Section:
    targets, labelled = _perception(env, "volume_m3", "rock")
    truth = data.rock_true_volumes(env.con) if targets else {}
    return volume_section(targets, labelled, env.features_hash, truth)


def _traces(env: _Env) -> Section:
    have = data.wrench_runs(env.con)
    if not have:
        return traces_section(have, (), trace_points=env.cfg.trace_points, max_traces=env.cfg.max_traces)
    chosen = choose_trace_runs(have, data.runs_with_events(env.con, env.push_hash), env.cfg.max_traces)
    samples = data.force_samples(env.con, chosen)
    events = data.trace_events(env.con, chosen, env.push_hash)
    traces = []
    for run in chosen:
        try:
            traces.append(_run_trace(env, run, *samples[run], events))
        except RUN_FAULTS as err:
            env.skip(run, "report", f"force trace: {fault_reason(err)}")
    return traces_section(have, traces, trace_points=env.cfg.trace_points, max_traces=env.cfg.max_traces,
                          names=data.run_names(env.con, chosen))


def _run_trace(
    env: _Env, run: str, t_ns: np.ndarray, f: np.ndarray, events: Sequence[Mapping[str, Any]]
) -> RunTrace:
    """One run's trace (at most ``trace_points`` samples) and its push events' rows: one run's
    failure here costs that run's trace only."""
    return run_trace(run, t_ns, f, events, env.cfg.trace_points)


def _quality(env: _Env) -> Section:
    inputs = data.quality_inputs(env.store, env.model, env.run_ids) if env.model is not None else None
    return quality_section(env.model, inputs, delta_n=env.delta_n, calibration_bins=env.cfg.calibration_bins,
                           calibration_min_n=env.cfg.calibration_min_n, model_problem=env.model_problem)


def _generalisation(env: _Env) -> Section:
    return generalisation_section(env.store.evaluations.table().to_pylist())


def _vpp(env: _Env) -> Section:
    if env.features_hash is None:
        return vpp_section((), (), (), None, env.delta_n)
    counts = data.vpp_rows(env.con, env.features_hash)
    if not counts:
        return vpp_section(counts, (), (), env.features_hash, env.delta_n)
    per_run = data.vpp_per_run(env.con, env.features_hash)
    return vpp_section(counts, per_run, env.run_outcomes(), env.features_hash, env.delta_n)


def _claims(env: _Env) -> Section:
    inputs = data.claims_inputs(env.con, env.store, env.model, env.run_ids, env.features_hash,
                                env.run_outcomes())
    seed = inputs.model.fit.seed if inputs.model is not None else 0
    return claims_section(inputs, delta_n=env.delta_n, seed=seed)


def _replay(env: _Env) -> Section:
    rows = data.replay_rows(env.con)
    chosen = choose_replays(rows, env.cfg.max_traces)
    samples = data.replay_samples(env.con, chosen)
    ensemble = data.ensemble_rows(env.con)
    band_chosen = choose_band_runs(ensemble)
    named = {r for r, _ in chosen} | {str(r["run_id"]) for r in ensemble}
    return replay_section(
        rows, chosen, samples, trace_points=env.cfg.trace_points, max_traces=env.cfg.max_traces,
        names=data.run_names(env.con, sorted(named)), ensemble=ensemble, band_chosen=band_chosen,
        band_samples=data.band_samples(env.con, band_chosen),
    )


_BUILDERS: Final[Mapping[str, Callable[[_Env], Section]]] = {
    "campaign": _campaign,
    "force": _force,
    "dependency": _dependency,
    "slope": _slope,
    "volume": _volume,
    "traces": _traces,
    "quality": _quality,
    "generalisation": _generalisation,
    "vpp": _vpp,
    "claims": _claims,
    "replay": _replay,
}
