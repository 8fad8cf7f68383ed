"""``workbench replay``: replay logged pushes against a MuJoCo twin built from the log; calibrate it."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any

import typer

from workbench.cli.common import DEFAULT_STORE, EXIT_FAILURE, StoreOpt, echo_err, format_table
from workbench.cli.skipped import echo_skipped, skipped_status

__all__ = ["register"]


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
    }


def replay(
    runs: Annotated[list[str], typer.Argument(help="Run ids to replay (with --calibrate: to fit on).")],
    store: StoreOpt = DEFAULT_STORE,
    params: Annotated[
        Path | None, typer.Option("--params", help="Replay parameter file ([replay] TOML).")
    ] = None,
    truth: Annotated[
        bool, typer.Option("--truth", help="Build the twin from the simulated run's truth sidecar.")
    ] = False,
    jobs: Annotated[int, typer.Option("--jobs", min=1, help="Worker processes.")] = 1,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object per run.")] = False,
    do_calibrate: Annotated[
        bool, typer.Option("--calibrate", help="Fit --param parameters to the runs.")
    ] = False,
    param: Annotated[
        list[str] | None,
        typer.Option(
            "--param", help="Parameter to calibrate (repeatable): mu, kinetic_ratio, tool_mu, kp, mass_scale."
        ),
    ] = None,
    held_out: Annotated[
        list[str] | None, typer.Option("--held-out", help="Runs to report held-out error on.")
    ] = None,
    held_out_cloud: Annotated[
        bool,
        typer.Option("--held-out-cloud", help="Build the held-out twins from the cloud even with --truth "
                                               "(calibrate on true geometry, check on perceived)."),
    ] = False,
    out: Annotated[
        Path, typer.Option("--out", help="Where --calibrate writes the calibrated parameters.")
    ] = Path("replay-calibrated.toml"),
) -> int:
    """Replay each run's logged push against a twin built from its point cloud (or its ground truth).

    A run that cannot be replayed is a SKIPPED line with its status and reason; the command exits 3
    (1 when no run could be replayed)."""
    from workbench.app.replay import calibrate_runs, replay_runs, skipped_replays
    from workbench.core import WorkbenchError
    from workbench.replay import load_params

    try:
        cfg = load_params(params)
        if do_calibrate:
            rep = calibrate_runs(
                store, runs, cfg, param or ["mu"], out, held_out=held_out or (), truth=truth, jobs=jobs,
                held_out_truth=False if held_out_cloud else None,
            )
            res = rep.result
            values = {n: float(getattr(res.params, n)) for n in res.names}
            doc: dict[str, Any] = {
                "params_file": str(rep.params_path),
                "method": res.method,
                "names": list(res.names),
                "values": values,
                "objective_initial": res.initial_objective,
                "objective": res.objective,
                "held_out_twins": rep.held_out_source,
                "held_out_before": _num(rep.held_out_before),
                "held_out_after": _num(rep.held_out_after),
                "path": [{"values": s.values, "objective": s.objective} for s in res.path],
                "skipped": [s.as_dict() for s in rep.skipped],
            }
            typer.echo(
                json.dumps(doc, indent=2)
                if json_out
                else "\n".join(
                    [
                        f"calibrated {', '.join(f'{k} = {v:.6g}' for k, v in values.items())} "
                        f"({res.method}, {len(res.path)} evaluations)",
                        f"mean nrmse_50ms on the fit runs: {res.initial_objective:.4f} -> "
                        f"{res.objective:.4f}",
                        f"held-out mean nrmse_50ms ({rep.held_out_source} twins): "
                        f"{rep.held_out_before:.4f} -> {rep.held_out_after:.4f}",
                        f"wrote {rep.params_path}",
                    ]
                )
            )
            echo_skipped(rep.skipped)
            return skipped_status(rep.skipped)
        outcomes = replay_runs(store, runs, cfg, truth=truth, jobs=jobs)
    except WorkbenchError as err:
        echo_err(f"error: {err}")
        return EXIT_FAILURE
    rows = [_row(o) for o in outcomes]
    if json_out:
        for r in rows:
            typer.echo(json.dumps(r))
    else:
        import pyarrow as pa

        cols = (
            "run_id",
            "status",
            "nrmse_50ms",
            "peak_error_n",
            "plateau_error_n",
            "lag_s",
            "moved_log",
            "moved_sim",
            "mass_kg",
        )
        typer.echo(format_table(pa.Table.from_pylist([{k: r[k] for k in cols} for r in rows]), "table"))
    skipped = skipped_replays(outcomes)
    echo_skipped(skipped)
    return skipped_status(skipped, len(outcomes) - len(skipped))


def register(app: typer.Typer) -> None:
    """Add ``replay`` to ``app``."""
    app.command("replay")(replay)
