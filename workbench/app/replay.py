"""The replay use case: gather each run's push from the store and its bag, replay it, store results.

For each run: the F/T samples (the wrench topic with the most samples), the end-effector poses
(``poses`` in the robot frame; the topic ``pose_topic`` or the one whose name says ``ee``), the
truth sidecar beside the bag (``<name>.truth.json``), the rock label and outcome (``labels`` view),
and for a cloud twin the last perceived frame whose features have a target obstacle: its cloud is
re-read from the run's source bag, carried into the robot frame through the bag's tf (as ingest
does) and featurised again for the per-point labels; a truth twin gets the simulated terrain the
sidecar records, generated again by the simulator. Runs replay in ``jobs`` worker processes
(:func:`~workbench.app.runloop.run_each`); results go to the ``replays`` and ``replay_traces``
tables under the key ``<params hash>`` (cloud twins) or ``<params hash>-truth`` (truth twins).

A run that cannot be replayed costs that run only: an error of
:data:`~workbench.app.faults.RUN_FAULTS` while its case is gathered, replayed or stored (or its worker
dies) is a ``failed`` outcome naming the reason, and the other runs go on. :func:`run_replay` is
``workbench replay``: a replay of the runs or, with ``calibrate``, a calibration.
"""

from __future__ import annotations

import functools
import json
import multiprocessing
import os
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from workbench.app.faults import RUN_FAULTS, SkippedRun, fault_reason, skipped_from
from workbench.app.frames import load_target_points, transform_buffer
from workbench.app.perception import PerceptionConfig
from workbench.app.runloop import die_with_parent, run_each
from workbench.core import ReplayError, WorkbenchError, config_hash, config_to_dict
from workbench.replay import (
    NOMINAL_PRIORS,
    CalibrationResult,
    CalibrationStep,
    CloudView,
    EnsemblePriors,
    PushLog,
    ReplayCase,
    ReplayOutcome,
    ReplayParams,
    calibrate,
    load_params,
    load_priors,
    mean_error,
    params_hash,
    replay_case,
    replay_ensemble,
    write_params,
)
from workbench.sim import truth_height_map
from workbench.store import Store, sql_string
from workbench.twin import HeightMap

if TYPE_CHECKING:
    from workbench.app.calibrate import LikelihoodCalibration

__all__ = ["CalibrationReport", "Ensemble", "ReplayResult", "ReplaySetup", "calibrate_runs", "load_case",
           "replay_key", "replay_runs", "run_replay", "sidecar_path", "skipped_replays"]


def replay_key(params: ReplayParams, truth: bool, ensemble: Ensemble | None = None) -> str:
    """Features-scope key of a replay's results: ``<params hash>[-truth]``, and for an ensemble
    ``-ens<K>-<seed>-<6 hex of the priors>`` (an ensemble never replaces a single twin's results)."""
    key = params_hash(params) + ("-truth" if truth else "")
    if ensemble is not None:
        key += f"-ens{ensemble.k}-{ensemble.seed}-{config_hash(ensemble.priors)[:6]}"
    return key


@dataclass(frozen=True)
class Ensemble:
    """An ensemble replay: ``k`` twins per run drawn with ``seed`` from ``priors`` (the nominal
    :data:`~workbench.replay.NOMINAL_PRIORS` unless a parameter file has ``[replay.ensemble]``)."""

    k: int
    seed: int = 0
    priors: EnsemblePriors = NOMINAL_PRIORS

    def __post_init__(self) -> None:
        if self.k < 2:
            raise ReplayError(f"an ensemble needs at least 2 twins (--ensemble); got {self.k}")


def sidecar_path(source: Path) -> Path:
    """``<name>.truth.json`` beside a bag (``<name>/``, ``<name>.bag`` or ``<name>.mcap``)."""
    name = source.name if source.is_dir() else source.stem
    return source.parent / f"{name}.truth.json"


def _label(store: Store, run_id: str) -> tuple[str | None, str | None]:
    """(rock, outcome) labels of a run; (None, None) when there are none or no labels view."""
    try:
        sql = f"SELECT rock, outcome FROM labels WHERE run_id = {sql_string(run_id)}"
        rows = store.query(sql).to_pylist()
    except WorkbenchError:
        return None, None
    if not rows:
        return None, None
    return rows[0].get("rock"), rows[0].get("outcome")


def load_case(
    store: Store, run_id: str, truth: bool, perception: PerceptionConfig, pose_topic: str | None = None
) -> ReplayCase:
    """Gather one run's replay inputs (never raises for missing data: the replay reports it).

    Makes several queries: call it inside :meth:`~workbench.store.Store.snapshot` to share one
    connection between them."""
    rid = sql_string(run_id)
    runs = store.query(f"SELECT source_path FROM runs WHERE run_id = {rid}").to_pylist()
    if not runs:
        raise WorkbenchError(
            f"no run {run_id!r} in the store at {store.root}; list runs with 'workbench runs'"
        )
    source = Path(str(runs[0]["source_path"]))
    topics = store.query(
        f"SELECT topic, count(*) AS n FROM wrench WHERE run_id = {rid} GROUP BY topic ORDER BY n DESC, topic"
    ).to_pylist()
    if topics:
        w = store.query(
            f"SELECT stamp_ns, fx, fy, fz FROM wrench WHERE run_id = {rid} AND topic = "
            f"{sql_string(str(topics[0]['topic']))} ORDER BY stamp_ns"
        )
        wrench_ns = w.column("stamp_ns").to_numpy().astype(np.int64)
        force = np.column_stack([w.column(c).to_numpy() for c in ("fx", "fy", "fz")]).astype(np.float64)
    else:
        wrench_ns, force = np.zeros(0, dtype=np.int64), np.zeros((0, 3))
    pose_topics = [
        r["topic"]
        for r in store.query(
            f"SELECT DISTINCT topic FROM poses WHERE run_id = {rid} AND frame_id = "
            f"{sql_string(perception.frames.robot_frame)} ORDER BY topic"
        ).to_pylist()
    ]
    chosen = (
        pose_topic
        if pose_topic in pose_topics
        else next(
            (t for t in pose_topics if "ee" in str(t).lower()),
            pose_topics[0] if len(pose_topics) == 1 else None,
        )
    )
    pose_ns = pose_m = pose_q = None
    if chosen is not None:
        p = store.query(
            f"SELECT stamp_ns, px, py, pz, qx, qy, qz, qw FROM poses WHERE run_id = {rid} AND "
            f"topic = {sql_string(str(chosen))} ORDER BY stamp_ns"
        )
        pose_ns = p.column("stamp_ns").to_numpy().astype(np.int64)
        pose_m = np.column_stack([p.column(c).to_numpy() for c in ("px", "py", "pz")]).astype(np.float64)
        pose_q = np.column_stack([p.column(c).to_numpy() for c in ("qx", "qy", "qz", "qw")]).astype(
            np.float64
        )
    sidecar = sidecar_path(source)
    truth_doc: dict[str, Any] | None = None
    if sidecar.is_file():
        try:
            truth_doc = json.loads(sidecar.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            truth_doc = None
    rock_label, outcome = _label(store, run_id)
    moved: bool | None = {"moved": True, "not_moved": False}.get(str(outcome)) if outcome else None
    if moved is None and truth_doc is not None and isinstance(truth_doc.get("moved"), bool):
        moved = bool(truth_doc["moved"])
    log = PushLog(
        wrench_ns=wrench_ns, force_n=force, pose_ns=pose_ns, pose_m=pose_m, pose_quat_xyzw=pose_q, moved=moved
    )
    if truth:
        return ReplayCase(run_id, "truth", log, truth=truth_doc, terrain=_truth_terrain(truth_doc))
    cloud = None
    points = load_target_points(store, run_id, perception.key)
    if points is None and store.query(
            f"SELECT 1 FROM obstacles WHERE run_id = {rid} AND is_target AND config_hash = "
            f"{sql_string(perception.key)} LIMIT 1").num_rows:
        raise WorkbenchError(f"run {run_id}: its features were stored without their target points (an "
                             "older workbench); recompute them with 'workbench features --force --runs "
                             f"{run_id}'")
    if points is not None:
        push_ns = int(pose_ns[0]) if pose_ns is not None and pose_ns.size else points.stamp_ns
        tf = transform_buffer(store.table("tf", [run_id]).to_pylist())
        truth_mass = float(truth_doc["mass_kg"]) if truth_doc and "mass_kg" in truth_doc else None
        cloud = CloudView(points_m=points.carried(tf, perception.frames.robot_frame, push_ns),
                          labels=points.labels, target=points.target, rock_label=rock_label,
                          truth_mass_kg=truth_mass)
    return ReplayCase(run_id, "cloud", log, cloud=cloud)


def _truth_terrain(truth: Mapping[str, Any] | None) -> HeightMap | None:
    """The simulated terrain a truth sidecar records, generated again (None when it records none)."""
    if truth is None:
        return None
    try:
        return truth_height_map(truth)
    except WorkbenchError:
        return None


def _nan(x: float | None) -> float:
    return float("nan") if x is None else float(x)


def _band_columns(outcome: ReplayOutcome) -> dict[str, Any]:
    """The ``replay_traces`` band columns at the compared samples (null where there is no band)."""
    c, e = outcome.comparison, outcome.ensemble
    assert c is not None
    if e is None:
        return {"f_q05_n": None, "f_q50_n": None, "f_q95_n": None}
    cols = {}
    pos = np.clip(np.searchsorted(e.stamp_ns, c.stamp_ns), 0, max(e.stamp_ns.size - 1, 0))
    hit = e.stamp_ns[pos] == c.stamp_ns if e.stamp_ns.size else np.zeros(c.stamp_ns.size, dtype=bool)
    for name, values in (("f_q05_n", e.q05_n), ("f_q50_n", e.q50_n), ("f_q95_n", e.q95_n)):
        cols[name] = pa.array(values[pos], mask=~hit, type=pa.float64())
    return cols


def _ensemble_columns(outcome: ReplayOutcome) -> dict[str, Any]:
    e = outcome.ensemble
    if e is None:
        return dict.fromkeys(_ENSEMBLE_KEYS)
    return {"ensemble_k": e.k, "ensemble_seed": e.seed, "band_coverage": e.band_coverage,
            "band_width_n": e.band_width_n, "p_moved": e.p_moved, "peak_crps_n": e.peak_crps_n,
            "plateau_crps_n": e.plateau_crps_n}


_ENSEMBLE_KEYS = ("ensemble_k", "ensemble_seed", "band_coverage", "band_width_n", "p_moved", "peak_crps_n",
                  "plateau_crps_n")


def store_outcome(store: Store, outcome: ReplayOutcome, params: ReplayParams,
                  ensemble: Ensemble | None = None) -> None:
    """Write one outcome's ``replays`` row and (when compared) its ``replay_traces``."""
    truth = outcome.source == "truth"
    key = replay_key(params, truth, ensemble)
    c = outcome.comparison
    row = {
        "params_hash": params_hash(params),
        "twin_source": outcome.source,
        "status": outcome.status,
        "message": outcome.message,
        "rmse_n": _nan(c.rmse_n if c else None),
        "rmse_50ms_n": _nan(c.rmse_50ms_n if c else None),
        "nrmse": _nan(c.nrmse if c else None),
        "nrmse_50ms": _nan(c.nrmse_50ms if c else None),
        "peak_error_n": _nan(c.peak_error_n if c else None),
        "plateau_error_n": _nan(c.plateau_error_n if c else None),
        "lag_s": _nan(c.lag_s if c else None),
        "moved_log": outcome.moved_log,
        "moved_sim": outcome.moved_sim,
        "mass_kg": _nan(outcome.mass_kg),
        "mu": _nan(outcome.mu),
        "slope_rad": _nan(outcome.slope_rad),
        "seconds": float(outcome.seconds),
        **_ensemble_columns(outcome),
    }
    with store.begin_run(outcome.run_id, scope_key=key, force=True) as writer:
        writer.append("replays", {k: [v] for k, v in row.items()})
        if c is not None:
            writer.append(
                "replay_traces",
                {
                    "params_hash": params_hash(params),
                    "stamp_ns": c.stamp_ns,
                    "f_log_n": c.f_log_n,
                    "f_sim_n": c.f_sim_n,
                    "fn_log_n": c.fn_log_n,
                    "fn_sim_n": c.fn_sim_n,
                    **_band_columns(outcome),
                },
            )
        ens = {} if ensemble is None else {"ensemble": {"k": ensemble.k, "seed": ensemble.seed,
                                                        "priors": config_to_dict(ensemble.priors)}}
        writer.set_provenance(
            **ens,
            replay_params=config_to_dict(params),
            twin_source=outcome.source,
            status=outcome.status,
            message=outcome.message,
        )
        writer.commit()


def _replay_one(
    store_root: str, run_id: str, params: ReplayParams, truth: bool, perception: PerceptionConfig,
    write: bool, ensemble: Ensemble | None = None,
) -> ReplayOutcome:
    store = Store.open(Path(store_root))
    try:
        with store.snapshot():  # the run's queries share one connection
            case = load_case(store, run_id, truth, perception)
        outcome = (replay_case(case, params) if ensemble is None
                   else replay_ensemble(case, params, ensemble.k, seed=ensemble.seed, priors=ensemble.priors))
    except RUN_FAULTS as err:
        outcome = _failed(run_id, truth, err)
    if write and store.has_run(run_id):
        try:
            store_outcome(store, outcome, params, ensemble)
        except RUN_FAULTS as err:
            outcome = _failed(run_id, truth, err, "its result could not be stored: ")
    return outcome


def _failed(run_id: str, truth: bool, err: BaseException, prefix: str = "") -> ReplayOutcome:
    return ReplayOutcome(run_id, "truth" if truth else "cloud", "failed", prefix + fault_reason(err))


def skipped_replays(outcomes: Sequence[ReplayOutcome]) -> tuple[SkippedRun, ...]:
    """The runs that could not be replayed (every status but ``ok``), with the status and reason."""
    return skipped_from("replay", [(o.run_id, f"{o.status}: {o.message}") for o in outcomes
                                   if o.status != "ok"])


def _pool(jobs: int) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                               initializer=die_with_parent, initargs=(os.getpid(),))


def replay_runs(
    store_root: Path,
    run_ids: Sequence[str] | None,
    params: ReplayParams,
    *,
    truth: bool = False,
    jobs: int = 1,
    perception: PerceptionConfig | None = None,
    write: bool = True,
    on_result: Callable[[ReplayOutcome], None] | None = None,
    ensemble: Ensemble | None = None,
    cluster: str | None = None,
) -> list[ReplayOutcome]:
    """Replay the runs (all committed runs when ``run_ids`` is empty) and store the results.

    ``run_ids`` are names of runs (ids, id prefixes, bag names or paths: see
    :meth:`~workbench.store.Store.resolve_runs`, which raises for a name that matches no run or
    several). Never raises for a run that cannot be replayed: its outcome (and ``replays`` row) says
    why (a worker that died is a ``failed`` outcome too). Results come back in run order;
    ``on_result`` sees each as it is ready. With ``ensemble`` each run is replayed by that many twins
    (:func:`~workbench.replay.replay_ensemble`; the runs, not the twins, go to the workers) and its
    results are stored under their own key (:func:`replay_key`). With ``cluster`` each run is a task
    of that Dask cluster (:func:`~workbench.app.runloop.run_each`; ``jobs`` unused).
    """
    store = Store.open(store_root)
    ids = store.resolve_runs(run_ids) if run_ids else store.run_ids()
    names = {r.run_id: r.name for r in store.run_names()}
    work = functools.partial(_replay_one, str(store.root), params=params, truth=truth,
                             perception=perception or PerceptionConfig(), write=write, ensemble=ensemble)
    return run_each(ids, work, jobs=jobs, on_result=on_result, start_method="spawn", progress="replay",
                    describe=lambda o: f"{names.get(o.run_id, o.run_id)} {o.status}",
                    on_fault=lambda rid, err: _failed(rid, truth, err, "the replay worker failed: "),
                    cluster=cluster, shared=store.root)


@dataclass(frozen=True)
class CalibrationReport:
    """A calibration over ``fit_runs``: the fit, where the parameter file went, and the error on the
    held-out runs before (nominal parameters) and after."""

    result: CalibrationResult
    params_path: Path
    fit_runs: tuple[str, ...]
    held_out_runs: tuple[str, ...]
    held_out_before: float
    held_out_after: float
    held_out: tuple[ReplayOutcome, ...]
    held_out_source: str = "cloud"
    skipped: tuple[SkippedRun, ...] = ()


class _PoolEvaluator:
    def __init__(self, pool: ProcessPoolExecutor | None) -> None:
        self.pool = pool

    def __call__(self, cases: Sequence[ReplayCase], params: ReplayParams) -> list[ReplayOutcome]:
        if self.pool is None or len(cases) <= 1:
            return [replay_case(c, params) for c in cases]
        return list(self.pool.map(replay_case, cases, [params] * len(cases)))


def calibrate_runs(
    store_root: Path,
    run_ids: Sequence[str],
    params: ReplayParams,
    names: Sequence[str],
    out_path: Path,
    *,
    held_out: Sequence[str] = (),
    truth: bool = False,
    held_out_truth: bool | None = None,
    jobs: int = 1,
    perception: PerceptionConfig | None = None,
    xtol: float = 1e-3,
    max_evaluations: int = 60,
    on_step: Callable[[CalibrationStep], None] | None = None,
) -> CalibrationReport:
    """Fit ``names`` to ``run_ids``, write the calibrated parameter file to ``out_path``, and replay
    ``held_out`` with the nominal and the calibrated parameters. ``truth`` builds the fit runs' twins
    from the truth sidecars; ``held_out_truth`` does so for the held-out runs (None: as ``truth``), so
    a friction fitted on true geometry can be checked on twins built from the cloud. A run whose
    case cannot be gathered is left out (``skipped`` says why); a :class:`ReplayError` when no fit
    run is left. Runs are named as :func:`replay_runs` says (a name that matches no run or several
    raises before anything runs)."""
    perc = perception or PerceptionConfig()
    store = Store.open(store_root)
    run_ids = store.resolve_runs(run_ids)
    held_out = store.resolve_runs(held_out)
    problems: dict[str, str] = {}
    fit_cases = _cases(store, run_ids, truth, perc, problems)
    if not fit_cases:
        why = "; ".join(f"{r}: {m}" for r, m in problems.items()) or "no run given"
        raise ReplayError(f"no run to calibrate on ({why})")
    held_from_truth = truth if held_out_truth is None else held_out_truth
    held_cases = _cases(store, held_out, held_from_truth, perc, problems)
    run_ids = [c.run_id for c in fit_cases]
    held_out = [c.run_id for c in held_cases]
    pool = _pool(jobs) if jobs > 1 else None
    try:
        evaluator = _PoolEvaluator(pool)
        result = calibrate(
            fit_cases,
            params,
            names,
            evaluate=evaluator,
            xtol=xtol,
            max_evaluations=max_evaluations,
            on_step=on_step,
        )
        before = evaluator(held_cases, params) if held_cases else []
        after = evaluator(held_cases, result.params) if held_cases else []
    finally:
        if pool is not None:
            pool.shutdown()
    fitted = ", ".join(f"{n} = {result.params.value(n):.6g}" for n in result.names)
    path = write_params(
        result.params,
        out_path,
        comment=(
            f"calibrated by workbench replay --calibrate on {len(fit_cases)} runs "
            f"({'truth' if truth else 'cloud'} twins): {fitted}\n"
            f"mean nrmse_50ms {result.initial_objective:.4f} -> {result.objective:.4f}"
        ),
    )
    return CalibrationReport(
        result=result,
        params_path=path,
        fit_runs=tuple(run_ids),
        held_out_runs=tuple(held_out),
        held_out_before=mean_error(before),
        held_out_after=mean_error(after),
        held_out=tuple(after),
        held_out_source="truth" if held_from_truth else "cloud",
        skipped=skipped_from("replay", problems),
    )


def _cases(store: Store, run_ids: Sequence[str], truth: bool, perception: PerceptionConfig,
           problems: dict[str, str]) -> list[ReplayCase]:
    """The replay cases of ``run_ids``; a run whose case cannot be gathered goes to ``problems``."""
    cases = []
    with store.snapshot():  # one connection for every run's queries
        for run_id in run_ids:
            try:
                cases.append(load_case(store, run_id, truth, perception))
            except RUN_FAULTS as err:
                problems[run_id] = fault_reason(err)
    return cases


@dataclass(frozen=True)
class ReplaySetup:
    """What ``workbench replay`` asks for: the runs (none: every committed run), the parameter file
    (None: the nominal one), truth or cloud twins and the worker count. With ``calibrate`` the
    parameters ``names`` (default ``physics.mu_static``) are fitted to the runs instead, the fit is
    checked on the ``held_out`` runs (twins from the cloud with ``held_out_cloud``) and the
    calibrated parameter file is written to ``out``. ``ensemble``: replay each run with that many
    twins drawn with ``seed`` (from the parameter file's ``[replay.ensemble]`` priors, else the
    nominal ones). ``objective`` of a calibration: ``likelihood`` (the posterior by ensemble
    likelihood, :func:`~workbench.app.calibrate.calibrate_by_likelihood`, ``ensemble`` twins per
    run and point, 8 by default) or ``nrmse`` (one twin's mean ``nrmse_50ms``, minimised).
    ``cluster``: the Dask cluster the replays run on (not with ``calibrate``)."""

    runs: tuple[str, ...] = ()
    params_file: Path | None = None
    truth: bool = False
    jobs: int = 1
    calibrate: bool = False
    names: tuple[str, ...] = ()
    held_out: tuple[str, ...] = ()
    held_out_cloud: bool = False
    out: Path = Path("replay-calibrated.toml")
    ensemble: int | None = None
    seed: int = 0
    objective: str = "likelihood"
    cluster: str | None = None


CALIBRATION_OBJECTIVES = ("likelihood", "nrmse")
"""What ``--calibrate`` fits by (:class:`ReplaySetup`'s ``objective``)."""

DEFAULT_CALIBRATION_TWINS = 8
"""Twins per run and parameter point of a likelihood calibration without ``--ensemble``."""


@dataclass(frozen=True)
class ReplayResult:
    """What :func:`run_replay` did: the replay's outcomes in run order, or the calibration."""

    outcomes: tuple[ReplayOutcome, ...] = ()
    calibration: CalibrationReport | None = None
    likelihood: LikelihoodCalibration | None = None

    @property
    def skipped(self) -> tuple[SkippedRun, ...]:
        """The runs left out (a calibration's) or not replayed (every status but ``ok``)."""
        if self.likelihood is not None:
            return self.likelihood.skipped
        return self.calibration.skipped if self.calibration is not None else skipped_replays(self.outcomes)

    @property
    def n_done(self) -> int | None:
        """Runs replayed (None for a calibration: it is done when it returns)."""
        if self.calibration is not None or self.likelihood is not None:
            return None
        return len(self.outcomes) - len(self.skipped)


def run_replay(store_root: Path, setup: ReplaySetup) -> ReplayResult:
    """``workbench replay``: replay ``setup.runs`` (:func:`replay_runs`) or, with
    ``setup.calibrate``, calibrate on them (:func:`calibrate_runs`)."""
    params = load_params(setup.params_file)
    priors = load_priors(setup.params_file)
    if setup.objective not in CALIBRATION_OBJECTIVES:
        raise ReplayError(f"unknown calibration objective {setup.objective!r}; choose from "
                          f"{', '.join(CALIBRATION_OBJECTIVES)}")
    if setup.cluster is not None and setup.calibrate:
        raise ReplayError("--cluster runs replays; --calibrate runs on this machine (use --jobs)")
    if not setup.calibrate:
        ens = None if setup.ensemble is None else Ensemble(setup.ensemble, setup.seed, priors)
        return ReplayResult(tuple(replay_runs(store_root, setup.runs, params, truth=setup.truth,
                                              jobs=setup.jobs, ensemble=ens, cluster=setup.cluster)))
    if setup.objective == "likelihood":
        from workbench.app.calibrate import calibrate_by_likelihood

        lik = calibrate_by_likelihood(store_root, setup.runs, params, setup.names or ("physics.mu_static",),
                                      setup.out, held_out=setup.held_out, truth=setup.truth, jobs=setup.jobs,
                                      held_out_truth=False if setup.held_out_cloud else None,
                                      k=setup.ensemble or DEFAULT_CALIBRATION_TWINS, seed=setup.seed,
                                      priors=priors)
        return ReplayResult(likelihood=lik)
    if setup.ensemble is not None:
        raise ReplayError("--objective nrmse fits single twins; --ensemble goes with --objective likelihood")
    report = calibrate_runs(store_root, setup.runs, params, setup.names or ("physics.mu_static",), setup.out,
                            held_out=setup.held_out, truth=setup.truth, jobs=setup.jobs,
                            held_out_truth=False if setup.held_out_cloud else None)
    return ReplayResult(calibration=report)
