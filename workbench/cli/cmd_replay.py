"""``workbench replay``: replay logged pushes against a MuJoCo twin built from the log; calibrate it.

Parameters -> :class:`~workbench.app.replay.ReplaySetup` -> :func:`~workbench.app.replay.run_replay`
-> printed result and exit status; errors go to the one boundary in :mod:`workbench.cli.main`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

from workbench.cli.cmdline import Argument, Group, Option, echo
from workbench.cli.common import DEFAULT_STORE, ClusterOpt, StoreOpt, format_table
from workbench.cli.skipped import echo_skipped, skipped_status

if TYPE_CHECKING:
    from workbench.app.calibrate import HeldOutScore, LikelihoodCalibration
    from workbench.app.replay import CalibrationReport, ReplayResult

__all__ = ["register"]

_NAMING = "a run id, a unique id prefix, the bag name (with or without the suffix) or the bag's path"
RunsArg = Annotated[list[str] | None, Argument(help=(
    f"Runs to replay (with --calibrate: to fit on; none: every run, the --held-out ones excepted), each "
    f"{_NAMING}."))]
ParamsOpt = Annotated[Path | None, Option("--params", help="Replay parameter file ([replay] TOML).")]
TruthOpt = Annotated[bool, Option("--truth", help=(
    "Build the twin from the simulated run's truth sidecar."))]
JobsOpt = Annotated[int, Option("--jobs", min=1, help="Worker processes.")]
JsonOpt = Annotated[bool, Option("--json", help="Print one JSON object per run.")]
CalibrateOpt = Annotated[bool, Option("--calibrate", help=(
    "Fit --param parameters to the runs: their posterior by the ensemble likelihood of each logged "
    "peak, plateau and outcome (--ensemble twins per run, 8 by default), written to --out."))]
ObjectiveOpt = Annotated[str, Option("--objective", help=(
    "What --calibrate fits by: likelihood (the posterior, by ensemble likelihood) or nrmse (one twin's "
    "mean nrmse_50ms, minimised; the old method)."))]
ParamOpt = Annotated[list[str] | None, Option("--param", help=(
    "Parameter to calibrate (repeatable): physics.mu_static (default), physics.mu_kinetic, "
    "physics.tool_mu, arm.kp_n_m, mass_scale."))]
HeldOutOpt = Annotated[list[str] | None, Option("--held-out", help="Runs to report held-out error on "
                                                                 "(named as the runs are).")]
HeldOutCloudOpt = Annotated[bool, Option("--held-out-cloud", help=(
    "Build the held-out twins from the cloud even with --truth (calibrate on true geometry, check on "
    "perceived)."))]
OutOpt = Annotated[Path, Option("--out", help="Where --calibrate writes the calibrated parameters.")]
EnsembleOpt = Annotated[int | None, Option("--ensemble", min=2, help=(
    "Replay each run with K twins drawn from the priors (friction, mass, the rock's initial pose; "
    "[replay.ensemble] of --params) and report the band's coverage of the log, p_moved and the CRPS of "
    "its peak and plateau. With --calibrate: the twins per run and parameter point."))]
SeedOpt = Annotated[int, Option("--seed", help="Seed of the --ensemble draws.")]

_TABLE_COLUMNS = ("run_id", "status", "nrmse_50ms", "peak_error_n", "plateau_error_n", "lag_s", "moved_log",
                  "moved_sim", "mass_kg")


def _num(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def _row(o: Any) -> dict[str, Any]:
    c = o.comparison
    return {
        "run_id": o.run_id,
        "twin_source": o.source,
        "status": o.status,
        "message": o.message,
        "rmse_n": _num(c.rmse_n if c else None),
        "rmse_50ms_n": _num(c.rmse_50ms_n if c else None),
        "nrmse": _num(c.nrmse if c else None),
        "nrmse_50ms": _num(c.nrmse_50ms if c else None),
        "peak_error_n": _num(c.peak_error_n if c else None),
        "plateau_error_n": _num(c.plateau_error_n if c else None),
        "lag_s": _num(c.lag_s if c else None),
        "moved_log": o.moved_log,
        "moved_sim": o.moved_sim,
        "mass_kg": _num(o.mass_kg),
        "mass_source": o.mass_source,
        "mu": _num(o.mu),
        "slope_rad": _num(o.slope_rad),
        "seconds": round(o.seconds, 3),
        **_ensemble_row(o.ensemble),
    }


def _ensemble_row(e: Any) -> dict[str, Any]:
    if e is None:
        return {}
    return {"ensemble_k": e.k, "ensemble_seed": e.seed, "band_coverage": _num(e.band_coverage),
            "band_width_n": _num(e.band_width_n), "p_moved": _num(e.p_moved),
            "peak_crps_n": _num(e.peak_crps_n), "plateau_crps_n": _num(e.plateau_crps_n)}


_ENSEMBLE_COLUMNS = ("band_coverage", "band_width_n", "p_moved")


def _echo_outcomes(res: ReplayResult, json_out: bool) -> None:
    rows = [_row(o) for o in res.outcomes]
    if json_out:
        for r in rows:
            echo(json.dumps(r))
        return
    import pyarrow as pa

    cols = _TABLE_COLUMNS + (_ENSEMBLE_COLUMNS if any(o.ensemble for o in res.outcomes) else ())
    echo(format_table(pa.Table.from_pylist([{k: r.get(k) for k in cols} for r in rows]), "table"))


def _echo_calibration(rep: CalibrationReport, json_out: bool) -> None:
    res = rep.result
    values = {n: res.params.value(n) for n in res.names}
    if json_out:
        echo(json.dumps({
            "params_file": str(rep.params_path), "method": res.method, "names": list(res.names),
            "values": values, "objective_initial": res.initial_objective, "objective": res.objective,
            "held_out_twins": rep.held_out_source, "held_out_before": _num(rep.held_out_before),
            "held_out_after": _num(rep.held_out_after),
            "path": [{"values": s.values, "objective": s.objective} for s in res.path],
            "skipped": [s.as_dict() for s in rep.skipped],
        }, indent=2))
        return
    echo("\n".join([
        f"calibrated {', '.join(f'{k} = {v:.6g}' for k, v in values.items())} ({res.method}, "
        f"{len(res.path)} evaluations)",
        f"mean nrmse_50ms on the fit runs: {res.initial_objective:.4f} -> {res.objective:.4f}",
        f"held-out mean nrmse_50ms ({rep.held_out_source} twins): {rep.held_out_before:.4f} -> "
        f"{rep.held_out_after:.4f}",
        f"wrote {rep.params_path}",
    ]))


def _score_dict(s: HeldOutScore | None) -> dict[str, Any] | None:
    if s is None:
        return None
    return {"n": s.n, "mean_loglik": _num(s.mean_loglik), "p_moved_right_side": s.right_side,
            "n_known_outcome": s.n_known, "median_band_coverage_moved": _num(s.median_coverage_moved)}


def _score_text(s: HeldOutScore) -> str:
    return (f"mean log-likelihood {s.mean_loglik:.2f} per run, p_moved right side {s.right_side} of "
            f"{s.n_known}, median band coverage of moved {s.median_coverage_moved:.3f}")


def _echo_likelihood(rep: LikelihoodCalibration, json_out: bool) -> None:
    post = rep.posterior
    if json_out:
        echo(json.dumps({
            "params_file": str(rep.params_path), "method": post.method, "names": list(post.names),
            "k": post.k, "seed": post.seed,
            "posterior": {n: {"mean": post.mean[n], "sd": post.sd[n], "sd_log": _num(post.sd_log[n]),
                              "interval_95": list(post.interval[n]), "mode": post.mode[n]}
                          for n in post.names},
            "fit_runs": list(rep.fit_runs), "held_out_runs": list(rep.held_out_runs),
            "held_out_twins": rep.held_out_source, "held_out_nominal": _score_dict(rep.held_out_nominal),
            "held_out_calibrated": _score_dict(rep.held_out_calibrated),
            "ensemble_mu_sigma": rep.priors.mu_sigma,
            "path": [{"values": s.values, "loglik": _num(s.loglik)} for s in post.path],
            "skipped": [s.as_dict() for s in rep.skipped],
        }, indent=2))
        return
    lines = []
    for n in post.names:
        lo, hi = post.interval[n]
        lines.append(f"{n}: posterior mean {post.mean[n]:.4g} (sd {post.sd[n]:.3g}), 95 % interval "
                     f"[{lo:.4g}, {hi:.4g}], mode {post.mode[n]:.4g}")
    lines.append(f"ensemble likelihood over {len(rep.fit_runs)} runs, {post.k} twins each, "
                 f"{len(post.path)} parameter points")
    if rep.held_out_nominal is not None and rep.held_out_calibrated is not None:
        lines.append(f"held-out ({len(rep.held_out_runs)} runs, {rep.held_out_source} twins), nominal: "
                     + _score_text(rep.held_out_nominal))
        lines.append("held-out, calibrated: " + _score_text(rep.held_out_calibrated))
    lines.append(f"wrote {rep.params_path} (ensembles drawn from it spread friction by "
                 f"{rep.priors.mu_sigma:.3g})")
    echo("\n".join(lines))


def replay(runs: RunsArg = None, store: StoreOpt = DEFAULT_STORE, params: ParamsOpt = None,
           truth: TruthOpt = False, jobs: JobsOpt = 1, json_out: JsonOpt = False,
           do_calibrate: CalibrateOpt = False,
           param: ParamOpt = None, held_out: HeldOutOpt = None, held_out_cloud: HeldOutCloudOpt = False,
           out: OutOpt = Path("replay-calibrated.toml"), ensemble: EnsembleOpt = None,
           seed: SeedOpt = 0, objective: ObjectiveOpt = "likelihood", cluster: ClusterOpt = None) -> int:
    """Replay each run's logged push against a twin built from its point cloud (or its ground truth).

    A run that cannot be replayed is a SKIPPED line with its status and reason; the command exits 3
    (1 when no run could be replayed)."""
    from workbench.app.cluster import cluster_address
    from workbench.app.replay import ReplaySetup, run_replay
    from workbench.cli.progress import feedback

    setup = ReplaySetup(runs=tuple(runs or ()), params_file=params, truth=truth, jobs=jobs,
                        calibrate=do_calibrate,
                        names=tuple(param or ()), held_out=tuple(held_out or ()),
                        held_out_cloud=held_out_cloud, out=out, ensemble=ensemble, seed=seed,
                        objective=objective, cluster=cluster_address(cluster, params))
    with feedback(item_lines=True, err=json_out):  # a line per run (on stderr under --json)
        res = run_replay(store, setup)
    if res.likelihood is not None:
        _echo_likelihood(res.likelihood, json_out)
    elif res.calibration is not None:
        _echo_calibration(res.calibration, json_out)
    else:
        _echo_outcomes(res, json_out)
    echo_skipped(res.skipped)
    return skipped_status(res.skipped, res.n_done)


def register(app: Group) -> None:
    """Add ``replay`` to ``app``."""
    app.command("replay")(replay)
