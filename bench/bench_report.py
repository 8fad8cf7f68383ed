"""Benchmark: ``workbench report`` on a store of 100 runs and 10,000 frames.

Builds the store by writing synthetic rows directly with the store's RunWriter (runs, 600 wrench
samples per run, one target obstacle per frame, one push event per run, terrain and rock labels),
fits a model on it, then times :func:`workbench.app.report.make_report` (HTML and PDF, every
figure and CSV), as ``workbench report`` runs it. Target: under 30 s on the 2-core machine.
Usage: ``python bench/bench_report.py [--runs 100] [--frames 10000] [--keep DIR]``.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from workbench.analysis import FEATURE_COLUMNS, DatasetConfig
from workbench.app.model import fit_model
from workbench.app.report import make_report
from workbench.core import config_hash
from workbench.store import LabelChange, Store

T0_NS = 1_700_000_000_000_000_000
FEATURES_HASH = "bench0report0000"
PUSH_HASH = config_hash(DatasetConfig().push)
TERRAINS = ("flat", "uphill", "downhill")


def build_store(root: Path, n_runs: int, n_frames: int, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    store = Store.open(root, create=True)
    per_run = n_frames // n_runs
    t = np.arange(0.0, 3.0, 0.005)
    stamps = T0_NS + np.round(t * 1e9).astype(np.int64)
    changes = []
    for i in range(n_runs):
        run_id = f"run{i:04d}"
        terrain, rock = TERRAINS[i % 3], f"rock{i % 6}"
        size = 0.005 * (1 + i % 6)
        f_max = 4.0 + 900.0 * size + (3.0 if terrain == "uphill" else 0.0) + rng.normal(0, 1.0)
        mag = np.interp(t, [0, 1, 1.5, 2, 2.05, 3], [0, 0, f_max, f_max, 0, 0]) + rng.normal(0, 0.05, t.size)
        with store.begin_run(run_id) as w:
            z = np.zeros(t.size)
            w.append(
                "wrench",
                {
                    "stamp_ns": stamps,
                    "log_time_ns": stamps,
                    "topic": "/ft",
                    "frame_id": "ft",
                    "fx": mag,
                    "fy": z,
                    "fz": z,
                    "tx": z,
                    "ty": z,
                    "tz": z,
                },
            )
            w.append(
                "runs",
                {
                    "source_path": [f"/bench/{run_id}.mcap"],
                    "format": ["mcap"],
                    "storage": ["mcap"],
                    "compression": ["none"],
                    "size_bytes": [1],
                    "start_ns": [T0_NS + i],
                    "end_ns": [T0_NS + 3 * 10**9],
                    "duration_s": [3.0],
                    "n_messages_announced": [t.size + per_run],
                    "n_messages_read": [t.size + per_run],
                    "n_frames": [per_run],
                    "n_wrench": [t.size],
                    "health": ["ok"],
                    "warnings": [[]],
                    "ingested_at_ns": [T0_NS],
                    "workbench_version": ["bench"],
                    "config_json": ["{}"],
                    "features_config_hash": [FEATURES_HASH],
                },
            )
            w.commit()
        cols: dict[str, object] = {
            "stamp_ns": T0_NS + np.arange(per_run, dtype=np.int64) * 100_000_000,
            "frame_index": np.arange(per_run),
            "topic": "/points",
            "obstacle": np.zeros(per_run, dtype=np.int64),
            "is_target": np.ones(per_run, dtype=bool),
            "config_hash": FEATURES_HASH,
            "vpp_class": rng.choice(["S", "P", "O"], size=per_run, p=[0.1, 0.8, 0.1]).tolist(),
        }
        for name in FEATURE_COLUMNS:
            cols[name] = rng.normal(1.0, 0.1, per_run)
        cols["n_points"] = np.full(per_run, 300)
        cols["n_surface"] = np.full(per_run, 900)
        cols["volume_m3"] = size * (1 + rng.normal(0, 0.1, per_run))
        cols["theta_rad"] = (np.pi / 2 - (0.2 if terrain == "uphill" else 0.0)) + rng.normal(0, 0.03, per_run)
        with store.begin_run(run_id, scope_key=FEATURES_HASH) as w:
            w.append("obstacles", cols)
            w.commit()
        with store.begin_run(run_id, scope_key=PUSH_HASH) as w:
            w.append(
                "push_events",
                {
                    "topic": "/ft",
                    "event": [0],
                    "onset_ns": [T0_NS + 10**9],
                    "trigger_ns": [T0_NS + 11 * 10**8],
                    "peak_ns": [T0_NS + 15 * 10**8],
                    "end_ns": [T0_NS + 205 * 10**7],
                    "f_max_n": [f_max],
                    "f_max_raw_n": [f_max],
                    "plateau_n": [f_max],
                    "plateau_s": [0.5],
                    "duration_s": [1.05],
                    "outcome_guess": ["moved"],
                    "baseline_n": [0.0],
                    "noise_n": [0.05],
                    "threshold_n": [0.5],
                    "n_samples": [210],
                    "ended_in_contact": [False],
                    "saturated": [False],
                    "config_hash": PUSH_HASH,
                },
            )
            w.commit()
        changes += [LabelChange(run_id, "terrain", terrain), LabelChange(run_id, "rock", rock)]
    store.labels.write(changes, author="bench", source="bench")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--frames", type=int, default=10_000)
    parser.add_argument("--keep", type=Path, default=None, help="keep the store and report here")
    args = parser.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="bench-report-"))
    try:
        t0 = time.perf_counter()
        build_store(work / "store", args.runs, args.frames)
        t1 = time.perf_counter()
        fit_model(work / "store", out=work / "model.pkl")
        t2 = time.perf_counter()
        result = make_report(work / "store", work / "report", model_path=work / "model.pkl", fmt="both")
        t3 = time.perf_counter()
        print(f"store build {t1 - t0:.1f} s ({args.runs} runs, {args.frames} frames); fit {t2 - t1:.1f} s")
        print(
            f"report (html + pdf, {len(result.files.figures) // 2} figures, {len(result.files.data)} CSVs, "
            f"{result.files.n_pages} pages): {t3 - t2:.1f} s  (target < 30 s)"
        )
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
