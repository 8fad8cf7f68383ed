"""The force-trace and replay sections: small multiples of a few runs' force over time.

Both are built in two steps, because which runs are drawn decides what the app reads: first the
selection (:func:`choose_trace_runs`, :func:`choose_replays`) from the per-run summaries, then the
section from the samples of the chosen runs. :func:`run_trace` thins one run's samples; the app calls
it run by run, so that a run whose samples cannot be drawn costs that run only.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from workbench.report.context import DataTable, Section
from workbench.report.sections import Rows

__all__ = [
    "COVERAGE_TARGET",
    "RunTrace",
    "choose_band_runs",
    "choose_replays",
    "choose_trace_runs",
    "replay_section",
    "run_trace",
    "traces_section",
]

COVERAGE_TARGET: Final = 0.75
"""The band coverage a moved push's ensemble should reach (issue 17): the line on its histogram."""

ENSEMBLE_COLUMNS: Final = ("run_id", "name", "ensemble_k", "band_coverage", "band_width_n", "p_moved",
                           "peak_crps_n", "plateau_crps_n", "nrmse_50ms", "moved_log")
"""The columns of the ``replay_ensemble`` table."""


@dataclass(frozen=True)
class RunTrace:
    """One run's drawn trace: rows of ``run_id``, ``t_s`` (from its first sample), ``force_n``; the
    rows of its push events; ``n_samples``: its wrench samples before thinning."""

    run_id: str
    trace_rows: tuple[dict[str, Any], ...]
    event_rows: tuple[dict[str, Any], ...]
    n_samples: int


def choose_trace_runs(wrench_runs: Sequence[str], with_events: Collection[str], max_traces: int) -> list[str]:
    """The runs drawn: those with push events first, then by run id, at most ``max_traces``.
    ``wrench_runs``: the selected runs with wrench samples."""
    ordered = sorted(wrench_runs, key=lambda r: (r not in with_events, r))
    return ordered[:max_traces]


def run_trace(
    run_id: str,
    t_ns: npt.NDArray[np.int64],
    force_n: npt.NDArray[np.float64],
    events: Rows,
    trace_points: int,
) -> RunTrace:
    """The trace of one run from its wrench samples (``t_ns`` (n,) time order, ``force_n`` (n,)
    |F|), thinned to at most ``trace_points`` rows, and the rows of its push events among ``events``
    (``run_id``, ``event``, ``onset_ns``, ``peak_ns``, ``end_ns``, ``f_max_n``) with the drawn force at
    each peak."""
    t0 = int(t_ns[0])
    step = max(1, math.ceil(t_ns.size / trace_points))
    trace_rows = [
        {"run_id": run_id, "t_s": (int(a) - t0) / 1e9, "force_n": float(b)}
        for a, b in zip(t_ns[::step], force_n[::step], strict=True)
    ]
    event_rows = []
    for e in (e for e in events if e["run_id"] == run_id):
        i = int(np.clip(np.searchsorted(t_ns, e["peak_ns"]), 0, t_ns.size - 1))
        event_rows.append(
            {
                "run_id": run_id,
                "event": e["event"],
                "onset_s": (e["onset_ns"] - t0) / 1e9,
                "peak_s": (e["peak_ns"] - t0) / 1e9,
                "end_s": (e["end_ns"] - t0) / 1e9,
                "peak_force_n": float(force_n[i]),
                "f_max_n": e["f_max_n"],
            }
        )
    return RunTrace(run_id, tuple(trace_rows), tuple(event_rows), int(t_ns.size))


def _named(trace_rows: Sequence[Mapping[str, Any]], names: Mapping[str, str]) -> list[dict[str, Any]]:
    """The rows with the run's bag name (``name``, None when ``names`` does not know the run)."""
    return [{**r, "name": names.get(r["run_id"])} for r in trace_rows]


def traces_section(
    wrench_runs: Sequence[str],
    traces: Sequence[RunTrace],
    *,
    trace_points: int,
    max_traces: int,
    names: Mapping[str, str] | None = None,
) -> Section:
    """The force traces of the drawn runs (``traces``, in order) of the ``wrench_runs``; ``names``:
    run id -> bag name, the title of each run's panel (column ``name`` of the ``traces`` table)."""
    if not wrench_runs:
        return Section(
            "traces",
            "Force traces.",
            missing="no wrench samples in the selected runs: the bags "
            "have no force-torque topic, or it was not selected at ingest",
        )
    trace_rows = _named([row for t in traces for row in t.trace_rows], names or {})
    event_rows = [row for t in traces for row in t.event_rows]
    n_samples = sum(t.n_samples for t in traces)
    caption = (
        f"Force magnitude |F| = √(fx²+fy²+fz²) of the raw wrench samples (N, untared) of "
        f"{len(traces)} of "
        f"{len(wrench_runs)} runs with wrench data ({n_samples} samples; at most {trace_points} "
        f"points "
        "drawn per run). Selection rule: runs with push events first, then by run id, capped at "
        f"{max_traces} (--max-traces). Shaded: push window onset→end; dashed: onset; ▼: peak "
        "(f_max in the CSV is the tared peak)."
    )
    return Section(
        "traces",
        caption,
        (
            DataTable.from_records("traces", ("run_id", "name", "t_s", "force_n"), trace_rows),
            DataTable.from_records(
                "events",
                ("run_id", "event", "onset_s", "peak_s", "end_s", "peak_force_n", "f_max_n"),
                event_rows,
            ),
        ),
    )


def choose_replays(replays: Rows, max_traces: int) -> list[tuple[str, str]]:
    """``(run_id, params_hash)`` of the replays drawn: the first compared one (status ok) of each
    run, in the order of ``replays`` (by run id), at most ``max_traces``."""
    chosen: list[tuple[str, str]] = []
    for r in replays:
        if r["status"] != "ok":
            continue
        if r["run_id"] not in {c[0] for c in chosen} and len(chosen) < max_traces:
            chosen.append((r["run_id"], r["params_hash"]))
    return chosen


def _finite(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def choose_band_runs(ensemble: Rows) -> list[tuple[str, str]]:
    """``(run_id, params_hash)`` of the ensemble replays whose bands are drawn: of the compared ones
    (status ok, a band coverage), the held push (``moved_log`` false) and then the moved push of median
    ``band_coverage`` (the lower of the middle two; ties by run id); a side without one is left out."""
    chosen: list[tuple[str, str]] = []
    for moved in (False, True):
        side = sorted(
            (r for r in ensemble if r.get("status") == "ok" and r.get("moved_log") is moved
             and _finite(r.get("band_coverage"))),
            key=lambda r: (float(r["band_coverage"]), str(r["run_id"])),
        )
        if side:
            pick = side[(len(side) - 1) // 2]
            chosen.append((str(pick["run_id"]), str(pick["params_hash"])))
    return chosen


def _band_rows(
    ensemble: Rows, band_chosen: Sequence[tuple[str, str]], band_samples: Mapping[str, Rows],
    names: Mapping[str, str], trace_points: int,
) -> list[dict[str, Any]]:
    outcome = {(r["run_id"], r["params_hash"]): bool(r["moved_log"]) for r in ensemble}
    out: list[dict[str, Any]] = []
    for run, params in band_chosen:
        rr = band_samples.get(run, ())
        if not rr:
            continue
        step = max(1, math.ceil(len(rr) / trace_points))
        t0 = rr[0]["stamp_ns"]
        out += [
            {"run_id": run, "name": names.get(run), "moved_log": outcome.get((run, params)),
             "t_s": (d["stamp_ns"] - t0) / 1e9, "f_log_n": d["f_log_n"], "f_q05_n": d["f_q05_n"],
             "f_q50_n": d["f_q50_n"], "f_q95_n": d["f_q95_n"]}
            for d in rr[::step]
        ]
    return out


def _ensemble_caption(ensemble: Rows, band_chosen: Sequence[tuple[str, str]]) -> str:
    ok = [r for r in ensemble if r.get("status") == "ok"]
    moved = [float(r["band_coverage"]) for r in ok
             if r.get("moved_log") is True and _finite(r.get("band_coverage"))]
    right = [r for r in ok if _finite(r.get("p_moved")) and r.get("moved_log") is not None
             and (float(r["p_moved"]) >= 0.5) == bool(r["moved_log"])]
    reached = sum(c >= COVERAGE_TARGET for c in moved)
    ks = sorted({int(r["ensemble_k"]) for r in ok if _finite(r.get("ensemble_k"))})
    return (
        f" Ensemble replays: {len(ok)} compared (K = {', '.join(map(str, ks)) or '?'}); moved pushes' band "
        f"coverage median {float(np.median(moved)) if moved else math.nan:.3g}, {reached} of {len(moved)} at "
        f"or above {COVERAGE_TARGET:g}; p_moved on the logged outcome's side of 0.5 in {len(right)} of "
        f"{sum(_finite(r.get('p_moved')) and r.get('moved_log') is not None for r in ok)}. Bands (5-95 % of "
        f"the twins, median line): the held and the moved push of median band coverage "
        f"({len(band_chosen)} drawn)."
    )


def replay_section(
    replays: Rows,
    chosen: Sequence[tuple[str, str]],
    samples: Mapping[str, Rows],
    *,
    trace_points: int,
    max_traces: int,
    names: Mapping[str, str] | None = None,
    ensemble: Rows = (),
    band_chosen: Sequence[tuple[str, str]] = (),
    band_samples: Mapping[str, Rows] | None = None,
) -> Section:
    """The replays' metrics and the traces of the ``chosen`` ones; with ensemble replays, their
    metrics and the bands of the ``band_chosen`` ones.

    ``replays``: one row per replay (``run_id``, ``params_hash``, ``status``, ``rmse_n``, ... as the
    ``replays`` table), by run id; ``samples``: run id -> the chosen replay's samples (``stamp_ns``,
    ``f_log_n``, ``f_sim_n``) in time order; ``names``: run id -> bag name, the title of each run's
    panel (column ``name`` of the ``replay_traces`` table); ``ensemble``: the ensemble replays (as the
    ``replays`` table, ``ensemble_k`` not null), by run id; ``band_chosen``: those drawn
    (:func:`choose_band_runs`); ``band_samples``: run id -> their samples (``stamp_ns``, ``f_log_n``,
    ``f_q05_n``, ``f_q50_n``, ``f_q95_n``) in time order. Without ensemble replays the section is the
    single-twin one."""
    if not replays:
        return Section(
            "replay",
            "Replay of logged pushes in the MuJoCo twin.",
            missing="no replay results: run `workbench replay` on the store",
        )
    ok = [r for r in replays if r["status"] == "ok"]
    trace_rows: list[dict[str, Any]] = []
    for run, _ in chosen:
        rr = samples.get(run, ())
        if not rr:
            continue
        step = max(1, math.ceil(len(rr) / trace_points))
        t0 = rr[0]["stamp_ns"]
        trace_rows += [
            {
                "run_id": run,
                "name": (names or {}).get(run),
                "t_s": (d["stamp_ns"] - t0) / 1e9,
                "f_log_n": d["f_log_n"],
                "f_sim_n": d["f_sim_n"],
            }
            for d in rr[::step]
        ]
    rmse = [float(r["rmse_n"]) for r in ok if r["rmse_n"] is not None and math.isfinite(r["rmse_n"])]
    caption = (
        f"{len(replays)} replay(s) of {len({r['run_id'] for r in replays})} runs, {len(ok)} compared "
        f"(status ok); "
        f"median RMSE {float(np.median(rmse)) if rmse else math.nan:.3g} N. Traces: the first "
        f"{len(chosen)} compared runs by run id (cap {max_traces}), tared push-axis force, "
        f"twin "
        "shifted by the fitted lag."
    )
    tables = [DataTable.from_records("replay_metrics", tuple(replays[0]), replays)]
    if ensemble:
        caption += _ensemble_caption(ensemble, band_chosen)
        named = names or {}
        ens_rows = [{k: named.get(str(r["run_id"])) if k == "name" else r.get(k) for k in ENSEMBLE_COLUMNS}
                    for r in ensemble if r.get("status") == "ok"]
        tables.append(DataTable.from_records("replay_ensemble", ENSEMBLE_COLUMNS, ens_rows))
        bands = _band_rows(ensemble, band_chosen, band_samples or {}, names or {}, trace_points)
        if bands:
            tables.append(DataTable.from_records(
                "replay_bands",
                ("run_id", "name", "moved_log", "t_s", "f_log_n", "f_q05_n", "f_q50_n", "f_q95_n"),
                bands,
            ))
    if trace_rows:
        tables.append(
            DataTable.from_records(
                "replay_traces", ("run_id", "name", "t_s", "f_log_n", "f_sim_n"), trace_rows
            )
        )
        return Section("replay", caption, tuple(tables))
    missing = "no replay compared a run (no status ok); see the metrics table"
    return Section("replay", caption, tuple(tables), missing=missing)
