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
from typing import Any

import numpy as np
import numpy.typing as npt

from workbench.report.context import DataTable, Section
from workbench.report.sections import Rows

__all__ = ["RunTrace", "choose_replays", "choose_trace_runs", "replay_section", "run_trace", "traces_section"]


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


def replay_section(
    replays: Rows,
    chosen: Sequence[tuple[str, str]],
    samples: Mapping[str, Rows],
    *,
    trace_points: int,
    max_traces: int,
    names: Mapping[str, str] | None = None,
) -> Section:
    """The replays' metrics and the traces of the ``chosen`` ones.

    ``replays``: one row per replay (``run_id``, ``params_hash``, ``status``, ``rmse_n``, ... as the
    ``replays`` table), by run id; ``samples``: run id -> the chosen replay's samples (``stamp_ns``,
    ``f_log_n``, ``f_sim_n``) in time order; ``names``: run id -> bag name, the title of each run's
    panel (column ``name`` of the ``replay_traces`` table)."""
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
    if trace_rows:
        tables.append(
            DataTable.from_records(
                "replay_traces", ("run_id", "name", "t_s", "f_log_n", "f_sim_n"), trace_rows
            )
        )
        return Section("replay", caption, tuple(tables))
    missing = "no replay compared a run (no status ok); see the metrics table"
    return Section("replay", caption, tuple(tables), missing=missing)
