"""The push-events use case: detect the pushes in stored runs' force streams into ``push_events``.

For every run (all committed runs, or the ones named) the ``wrench`` rows are read per topic,
:func:`workbench.features.detect_pushes` finds the pushes, and the events are committed as the run's
``push_events`` under the push config's hash (``features/<hash>/<run_id>/``), with the detector's
health warnings and the config in the unit's provenance. A run with no wrench data, a flat or a
saturated signal gets a warning, never an error; a run already computed with the same config is
skipped unless ``force``. A run whose detection fails (an error of :data:`~workbench.app.faults.RUN_FAULTS`)
gets a ``failed`` result naming the reason, nothing is stored for it, and the other runs go on.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pyarrow as pa

from workbench.app.faults import SkippedRun, fault_reason, skipped_from
from workbench.app.provenance import package_versions
from workbench.app.runloop import run_each
from workbench.core import config_hash, config_to_dict, load_config
from workbench.features.push import PushConfig, PushDetection, detect_pushes
from workbench.store import Store

__all__ = ["PushRunResult", "compute_push_events", "detect_run_pushes", "load_push_config",
           "push_event_columns", "skipped_pushes"]

PushStatus = Literal["computed", "exists", "failed"]


@dataclass(frozen=True)
class PushRunResult:
    """Outcome for one run: ``status`` ``computed``, ``exists`` (already there, not recomputed) or
    ``failed`` (nothing stored; ``reason`` says why, and the warnings repeat it), the number of
    pushes, the run's f_max (None without a push) and the health warnings (each prefixed with its
    topic)."""

    run_id: str
    status: PushStatus
    n_events: int
    f_max_n: float | None
    warnings: tuple[str, ...]
    config_hash: str
    reason: str = ""


def load_push_config(path: Path | None, overrides: dict[str, Any] | None = None) -> PushConfig:
    """The ``[push]`` section of a TOML file (defaults when ``path`` is None)."""
    return load_config(PushConfig, path, overrides, section="push")


def detect_run_pushes(wrench: pa.Table, config: PushConfig) -> dict[str, PushDetection]:
    """Push detections per topic of one run's ``wrench`` rows (stamp order; no topic: empty dict)."""
    out: dict[str, PushDetection] = {}
    if wrench.num_rows == 0:
        return out
    topics = np.asarray(wrench.column("topic").to_pylist(), dtype=object)
    stamps = wrench.column("stamp_ns").to_numpy()
    force = np.column_stack([wrench.column(c).to_numpy() for c in ("fx", "fy", "fz")])
    for topic in sorted(set(topics.tolist())):
        rows = np.flatnonzero(topics == topic)
        order = rows[np.argsort(stamps[rows], kind="stable")]
        out[str(topic)] = detect_pushes(stamps[order], force[order], config)
    return out


def push_event_columns(detections: dict[str, PushDetection]) -> dict[str, list[Any]]:
    """The ``push_events`` columns (without run_id and config_hash) for one run's detections."""
    cols: dict[str, list[Any]] = {k: [] for k in (
        "topic", "event", "onset_ns", "trigger_ns", "peak_ns", "end_ns", "f_max_n", "f_max_raw_n",
        "plateau_n", "plateau_s", "duration_s", "outcome_guess", "baseline_n", "noise_n", "threshold_n",
        "n_samples", "ended_in_contact", "saturated")}
    for topic, det in detections.items():
        for ev in det.events:
            cols["topic"].append(topic)
            for name in list(cols)[1:]:
                cols[name].append(getattr(ev, name))
    return cols


def _warnings(detections: dict[str, PushDetection]) -> tuple[str, ...]:
    if not detections:
        return ("no wrench topic: the run has no force data, so no push and no f_max",)
    return tuple(f"{topic}: {w}" for topic, det in detections.items() for w in det.warnings)


def compute_push_events(store_root: Path, config: PushConfig | None = None,
                        run_ids: Sequence[str] | None = None, *, force: bool = False,
                        on_result: Callable[[PushRunResult], None] | None = None,
                        cluster: str | None = None) -> list[PushRunResult]:
    """Detect and store the push events of ``run_ids`` (default: every run) in the store.

    Returns one result per run in order (``on_result`` sees each as it finishes); a run whose
    detection fails is a ``failed`` result and the others go on. ``run_ids`` are names of runs (ids,
    id prefixes, bag names or paths; see :meth:`~workbench.store.Store.resolve_runs`). Raises
    :class:`~workbench.core.errors.StoreError` for a missing store or a name that matches no run or
    several. With ``cluster`` each run is a task of that Dask cluster
    (:func:`~workbench.app.runloop.run_each`).
    """
    cfg = config or PushConfig()
    key = config_hash(cfg)
    store = Store.open(store_root)
    ids = store.run_ids() if run_ids is None else store.resolve_runs(run_ids)

    def failed(run_id: str, err: BaseException) -> PushRunResult:
        why = fault_reason(err)
        return PushRunResult(run_id, "failed", 0, None, (f"push detection failed: {why}",), key, why)

    names = {r.run_id: r.name for r in store.run_names()}
    work = functools.partial(_one, store, cfg=cfg, key=key, force=force)
    return run_each(ids, work, on_result=on_result, on_fault=failed, progress="push events",
                    describe=lambda r: f"{names.get(r.run_id, r.run_id)} {r.status}", cluster=cluster,
                    shared=store.root)


def skipped_pushes(results: Sequence[PushRunResult]) -> tuple[SkippedRun, ...]:
    """The runs whose push detection failed, with the reason."""
    return skipped_from("push_events", [(r.run_id, r.reason) for r in results if r.status == "failed"])


def _existing(store: Store, run_id: str, key: str) -> PushRunResult:
    events = store.table("push_events", [run_id], scope_key=key)
    prov = store.manifest(run_id, key).get("provenance", {})
    warnings = prov.get("warnings", []) if isinstance(prov, dict) else []
    import pyarrow.compute as pc  # 0.1-0.2 s on import, and ingest --no-features never gets here

    f_max = pc.max(events.column("f_max_n")).as_py() if events.num_rows else None
    return PushRunResult(run_id, "exists", events.num_rows, f_max, tuple(map(str, warnings)), key)


def _one(store: Store, run_id: str, cfg: PushConfig, key: str, force: bool) -> PushRunResult:
    if not store.has_run(run_id):
        store.table("runs", [run_id])  # raises the store's "no run" error
    if store.has_run(run_id, key) and not force:
        return _existing(store, run_id, key)
    detections = detect_run_pushes(store.table("wrench", [run_id]), cfg)
    cols = push_event_columns(detections)
    warnings = _warnings(detections)
    f_max = max((d.f_max_n for d in detections.values() if d.f_max_n is not None), default=None)
    with store.begin_run(run_id, scope_key=key, force=force) as writer:
        if writer.already_committed and not force:
            return _existing(store, run_id, key)
        if cols["topic"]:
            writer.append("push_events", cols)
        writer.set_provenance(kind="push_events", config=config_to_dict(cfg), warnings=list(warnings),
                              versions=package_versions())
        writer.commit()
    return PushRunResult(run_id, "computed", len(cols["topic"]), f_max, warnings, key)
