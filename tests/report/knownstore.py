"""A small store with known numbers (runs, labels, obstacles, push events, wrench) written directly
through the store's RunWriter, for the report tests."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.analysis import FEATURE_COLUMNS, DatasetConfig
from workbench.core import config_hash
from workbench.store import LabelChange, Store

T0_NS = 1_700_000_000_000_000_000
FEATURES_HASH = "feedfacefeedface"
PUSH_HASH = config_hash(DatasetConfig().push)
FRAMES_PER_RUN = 4


@dataclass(frozen=True)
class KnownRun:
    """One run of the known store: its labels (None: unlabelled), f_max and per-frame theta/volume."""

    run_id: str
    terrain: str | None
    rock: str | None
    f_max_n: float
    theta_rad: Sequence[float]
    volume_m3: Sequence[float]
    valid: bool = True
    vpp_class: str = "P"


KNOWN: tuple[KnownRun, ...] = (
    KnownRun("run_a", "flat", "r1", 10.0, (1.50, 1.60, 1.55, 1.57), (0.010, 0.012, 0.011, 0.013)),
    KnownRun("run_b", "flat", "r1", 12.0, (1.52, 1.58, 1.56, 1.54), (0.011, 0.010, 0.012, 0.011)),
    KnownRun(
        "run_c", "flat", "r2", 25.0, (1.57, 1.57, 1.56, 1.58), (0.030, 0.031, 0.029, 0.030), vpp_class="S"
    ),
    KnownRun("run_d", "uphill", "r1", 15.0, (1.30, 1.32, 1.31, 1.29), (0.012, 0.011, 0.013, 0.012)),
    KnownRun("run_e", "uphill", "r1", 19.0, (1.28, 1.33, 1.30, 1.31), (0.010, 0.012, 0.011, 0.012)),
    KnownRun(
        "run_f", "uphill", "r2", 40.0, (1.31, 1.30, 1.32, 1.29), (0.031, 0.030, 0.032, 0.031), valid=False
    ),
    KnownRun("run_g", None, None, 30.0, (1.40, 1.41, 1.42, 1.43), (0.020, 0.021, 0.022, 0.020)),
)
"""The known store: two flat/r1 runs (f_max 10 and 12: mean 11, std sqrt 2), one flat/r2 (25), two
uphill/r1 (15 and 19: mean 17, std 2 sqrt 2), an invalid uphill/r2 run and an unlabelled run."""


def write_known_run(
    store: Store, run: KnownRun, *, seed: int, wrench: bool = True, features: bool = True, push: bool = True,
    source_dir: str = "/data",
) -> None:
    """Commit ``run``: its runs row (its bag ``<source_dir>/<run_id>.mcap``), a wrench trace peaking at
    f_max, its obstacles and push event."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 3.0, 0.01)
    mag = np.interp(t, [0.0, 1.0, 1.5, 2.0, 2.05, 3.0], [0.0, 0.0, run.f_max_n, run.f_max_n, 0.0, 0.0])
    stamps = T0_NS + np.round(t * 1e9).astype(np.int64)
    n_w = int(t.size) if wrench else 0
    with store.begin_run(run.run_id) as w:
        if wrench:
            w.append(
                "wrench",
                {
                    "stamp_ns": stamps,
                    "log_time_ns": stamps,
                    "topic": "/ft",
                    "frame_id": "ft",
                    "fx": mag,
                    "fy": np.zeros(n_w),
                    "fz": np.zeros(n_w),
                    "tx": np.zeros(n_w),
                    "ty": np.zeros(n_w),
                    "tz": np.zeros(n_w),
                },
            )
        w.append(
            "runs",
            {
                "source_path": [f"{source_dir}/{run.run_id}.mcap"],
                "format": ["mcap"],
                "storage": ["mcap"],
                "compression": ["none"],
                "size_bytes": [1],
                "start_ns": [T0_NS + seed],
                "end_ns": [T0_NS + 3 * 10**9],
                "duration_s": [3.0],
                "n_messages_announced": [n_w + FRAMES_PER_RUN + 1],
                "n_messages_read": [n_w + FRAMES_PER_RUN],
                "n_frames": [FRAMES_PER_RUN],
                "n_wrench": [n_w],
                "health": ["damaged" if seed == 0 else "ok"],
                "warnings": [[]],
                "ingested_at_ns": [T0_NS],
                "workbench_version": ["test"],
                "config_json": ["{}"],
                "features_config_hash": [FEATURES_HASH if features else None],
            },
        )
        w.commit()
    if features:
        n = FRAMES_PER_RUN
        cols: dict[str, object] = {
            "stamp_ns": T0_NS + np.arange(n, dtype=np.int64) * 500_000_000,
            "frame_index": np.arange(n),
            "topic": "/points",
            "obstacle": np.zeros(n, dtype=np.int64),
            "is_target": np.ones(n, dtype=bool),
            "vpp_class": run.vpp_class,
            "config_hash": FEATURES_HASH,
        }
        for name in FEATURE_COLUMNS:
            cols[name] = rng.normal(1.0, 0.1, size=n)
        cols["n_points"] = np.full(n, 300)
        cols["n_surface"] = np.full(n, 900)
        cols["theta_rad"] = np.asarray(run.theta_rad)
        cols["volume_m3"] = np.asarray(run.volume_m3)
        with store.begin_run(run.run_id, scope_key=FEATURES_HASH) as w:
            w.append("obstacles", cols)
            clutter = dict(cols)
            clutter.update(
                obstacle=np.ones(n, dtype=np.int64),
                is_target=np.zeros(n, dtype=bool),
                theta_rad=np.full(n, 9.0),
                volume_m3=np.full(n, 9.0),
                vpp_class="O",
            )
            w.append("obstacles", clutter)
            w.commit()
    if push:
        with store.begin_run(run.run_id, scope_key=PUSH_HASH) as w:
            w.append(
                "push_events",
                {
                    "topic": "/ft",
                    "event": [0],
                    "onset_ns": [T0_NS + 10**9],
                    "trigger_ns": [T0_NS + 11 * 10**8],
                    "peak_ns": [T0_NS + 15 * 10**8],
                    "end_ns": [T0_NS + 205 * 10**7],
                    "f_max_n": [run.f_max_n],
                    "f_max_raw_n": [run.f_max_n],
                    "plateau_n": [run.f_max_n],
                    "plateau_s": [0.5],
                    "duration_s": [1.05],
                    "outcome_guess": ["moved"],
                    "baseline_n": [0.0],
                    "noise_n": [0.01],
                    "threshold_n": [0.5],
                    "n_samples": [105],
                    "ended_in_contact": [False],
                    "saturated": [False],
                    "config_hash": PUSH_HASH,
                },
            )
            w.commit()


def label_runs(store: Store, runs: Sequence[KnownRun]) -> None:
    changes = []
    for r in runs:
        if r.terrain is None:
            continue
        changes += [LabelChange(r.run_id, "terrain", r.terrain), LabelChange(r.run_id, "rock", r.rock)]
        if not r.valid:
            changes.append(LabelChange(r.run_id, "valid", False))
    store.labels.write(changes, author="test", source="test")


def make_known_store(root: Path) -> Path:
    """The store of :data:`KNOWN` at ``root``, labelled."""
    store = Store.open(root, create=True)
    for i, run in enumerate(KNOWN):
        write_known_run(store, run, seed=i)
    label_runs(store, KNOWN)
    return root
