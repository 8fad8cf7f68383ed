"""Benchmark: ``workbench fit`` on a million synthetic frames, and ``workbench predict`` throughput.

Builds a store of ``--runs`` runs with ``--rows`` frames in all (target obstacles whose peak push force
follows a linear law of their features, push events written directly), then measures, ``--repeat``
times each:

* the dataset build from the store (DuckDB join of obstacles, push events and labels);
* the fit core: both splits, 5-fold grouped CV and the final fit (StandardScaler + BayesianRidge);
* ``fit_model`` end to end, as ``workbench fit`` runs it (dataset, fit and evaluation, model file);
* ``predict_frames`` on every row (rows/s), and ``predict`` end to end for every run (store read,
  scoring, predictions written back; rows/s).

Target: the end-to-end fit under 30 s on 2 cores. Usage:
``python bench/bench_fit.py [--rows 1000000] [--runs 100] [--repeat 1] [--keep DIR]``. Medians are
printed.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

T0_NS = 1_700_000_000_000_000_000
FEATURES_HASH = "be0cbe0cbe0cbe0c"
LAW = {"volume_m3": 900.0, "shape_score": 30.0, "slope_rad": 25.0, "cx": -1.5}


def build_store(root: Path, n_rows: int, n_runs: int, seed: int = 0) -> None:
    """Runs with per-frame target obstacles and one push event each."""
    from workbench.analysis import FEATURE_COLUMNS, DatasetConfig
    from workbench.core import config_hash
    from workbench.store import Store

    store = Store.open(root, create=True)
    push_hash = config_hash(DatasetConfig().push)
    rng = np.random.default_rng(seed)
    per = n_rows // n_runs
    d = len(FEATURE_COLUMNS)
    beta = np.array([LAW.get(c, 0.0) for c in FEATURE_COLUMNS])
    scale = np.full(d, 0.1)
    scale[FEATURE_COLUMNS.index("volume_m3")] = 0.005
    for i in range(n_runs):
        run_id = f"run{i:05d}"
        look = rng.normal(size=d) * scale + 1.0
        frames = look + 0.05 * scale * rng.normal(size=(per, d))
        frames[:, FEATURE_COLUMNS.index("n_points")] = 400
        frames[:, FEATURE_COLUMNS.index("n_surface")] = 900
        f_max = float(4.0 + look @ beta + rng.normal())
        with store.begin_run(run_id) as w:
            w.append("runs", {
                "source_path": [f"/bench/bag_flat_rock{i % 6}_{i}.bag"], "format": ["mcap"],
                "storage": ["mcap"], "compression": ["none"], "size_bytes": [1], "start_ns": [T0_NS],
                "end_ns": [T0_NS],
                "duration_s": [0.0], "n_messages_announced": [None], "n_messages_read": [per],
                "n_frames": [per], "n_wrench": [0], "health": ["ok"], "warnings": [[]],
                "ingested_at_ns": [T0_NS], "workbench_version": ["bench"], "config_json": ["{}"],
                "features_config_hash": [FEATURES_HASH]})
            w.commit()
        cols: dict[str, Any] = {"stamp_ns": T0_NS + np.arange(per, dtype=np.int64) * 10**8,
                                "frame_index": np.arange(per), "topic": "/camera/points",
                                "obstacle": np.zeros(per, dtype=np.int64),
                                "is_target": np.ones(per, dtype=bool), "vpp_class": "P"}
        cols.update({c: frames[:, j] for j, c in enumerate(FEATURE_COLUMNS)})
        with store.begin_run(run_id, scope_key=FEATURES_HASH) as w:
            w.append("obstacles", cols)
            w.commit()
        with store.begin_run(run_id, scope_key=push_hash) as w:
            w.append("push_events", {
                "topic": "/ft", "event": [0], "onset_ns": [T0_NS], "trigger_ns": [T0_NS], "peak_ns": [T0_NS],
                "end_ns": [T0_NS], "f_max_n": [f_max], "f_max_raw_n": [f_max], "plateau_n": [f_max],
                "plateau_s": [0.5], "duration_s": [1.0], "outcome_guess": ["unknown"], "baseline_n": [0.0],
                "noise_n": [0.05], "threshold_n": [0.5], "n_samples": [100], "ended_in_contact": [False],
                "saturated": [False]})
            w.commit()


def timed(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--keep", type=Path, default=None, help="Keep the store and model here.")
    args = ap.parse_args()

    from workbench.analysis import (
        FitConfig,
        build_dataset,
        fit_and_evaluate,
        load_model,
        matrices,
        predict_frames,
    )
    from workbench.app.model import ModelSetup, fit_model, predict
    from workbench.store import Store

    work = args.keep or Path(tempfile.mkdtemp(prefix="bench-fit-"))
    root = work / "store"
    if root.exists():
        shutil.rmtree(root)
    t = time.perf_counter()
    build_store(root, args.rows, args.runs)
    print(f"store: {args.rows:,} frames in {args.runs} runs built in {time.perf_counter() - t:.1f} s")
    store = Store.open(root, readonly=True)

    s, ds = timed(lambda: build_dataset(store), args.repeat)
    print(f"dataset build:           {s:7.2f} s  ({ds.n_rows:,} rows)")
    cfg = FitConfig()
    data = matrices(ds.table, cfg.features, cfg.target)
    s, _ = timed(lambda: fit_and_evaluate(data, cfg), args.repeat)
    print(f"fit core (2 splits, 5-fold CV, final fit): {s:7.2f} s")
    model_path = work / "model.pkl"
    s, res = timed(lambda: fit_model(root, ModelSetup(), model_path), args.repeat)
    verdict = "meets" if s < 30 else "MISSES"
    print(f"workbench fit end to end: {s:7.2f} s  ({verdict} the 30 s target); run-split R2 "
          f"{res.evaluation.headline.metrics['r2']:.3f}")

    model = load_model(model_path)
    s, out = timed(lambda: predict_frames(model, ds.table), args.repeat)
    print(f"predict_frames:          {s:7.2f} s  ({out.num_rows / s:,.0f} rows/s)")
    ids = list(ds.run_ids)
    s, pred = timed(lambda: predict(root, model_path, run_ids=ids), args.repeat)
    print(f"workbench predict end to end ({len(ids)} runs, stored): {s:7.2f} s  "
          f"({pred.table.num_rows / s:,.0f} rows/s)")
    if args.keep is None:
        shutil.rmtree(work)


if __name__ == "__main__":
    main()
