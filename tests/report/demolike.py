"""A report context the size and shape of the 90-run demo's (3 terrains x 6 rocks, 12 force traces,
12 replays, two model splits of about 500 frames, bag names as titles), made from the section
functions without a store or a fit: the figure layout tests draw every figure of it in a second."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
import pyarrow as pa

from workbench.report import (
    DataTable,
    DependencyInputs,
    ReportContext,
    Section,
    campaign_section,
    choose_replays,
    dependency_section,
    force_section,
    replay_section,
    run_trace,
    slope_section,
    traces_section,
    volume_section,
    vpp_section,
)
from workbench.report.quality import calibration_bins, wilson_interval

TERRAINS = ("downhill", "flat", "uphill")
ROCKS = tuple(f"rock{i}" for i in range(6))
TRUE_VOLUME_M3 = {"rock0": 0.0141, "rock1": 0.00305, "rock2": 0.00177, "rock3": 0.000509,
                  "rock4": 0.000353, "rock5": 0.000226}
"""The demo's rocks: one big one, two middling, three small (they span two orders of magnitude)."""
DELTA_N = 20.0
FRAMES = 21


def _runs(rng: np.random.Generator) -> list[dict[str, Any]]:
    runs = []
    for i in range(90):
        terrain, rock = TERRAINS[(i // 6) % 3], ROCKS[i % 6]
        held = rock in ("rock0", "rock1") or (rock == "rock2" and terrain == "uphill")
        f = 20.0 + abs(rng.normal(2.0, 3.0)) if held else rng.uniform(2.0, 19.0) / (1 + ROCKS.index(rock) % 3)
        runs.append({"run_id": f"{i:02d}c7f8f9a2e5a6006b588035", "name": f"sim_{terrain}_{rock}_run{i:03d}",
                     "terrain": terrain, "rock": rock, "valid": i != 7,
                     "outcome": "not_moved" if held else "moved", "f_max_n": float(f)})
    return runs


class _Model:
    """What the dependency section reads of a model: its coefficients, and a linear prediction of
    about the demo's size (volume dominates) with a 2.5 N predictive std."""

    model_id = "5e1f2d3c4b5a6978"
    estimator = "censored_bayes"
    run_ids: tuple[str, ...] = ()
    delta_n = DELTA_N
    features = ("cx", "cy", "volume_m3", "shape_score", "theta_rad", "g")
    slopes = np.array([1.5, -37.0, 6300.0, -8.7, 10.4, 1.0])

    def predict(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return -16.4 + x @ self.slopes, np.full(x.shape[0], 2.5)

    metrics: ClassVar[dict[str, Any]] = {
        "n_runs": 87,
        "n_rows": 1784,
        "intercept_n": -16.369393468795522,
        "coefficients": {
            name: {"coef": c, "std": 0.1 + abs(c) / 10, "coef_original": 3 * c, "std_original": 0.3, "vif": v}
            for name, c, v in (("cx", 0.93, 1.2), ("cy", -0.41, 1.1), ("volume_m3", 7.9, 14.0),
                               ("shape_score", 0.05, 12.5), ("theta_rad", -2.2, 1.4), ("g", 1.1, 2.0))
        },
    }


def _quality(rng: np.random.Generator, runs: list[dict[str, Any]]) -> Section:
    predictions, metrics, confusion, calibration = [], [], [], []
    for split in ("run", "random"):
        n = 528 if split == "run" else 535
        y = np.where(rng.random(n) < 0.45, rng.uniform(19.5, 28.0, n), rng.uniform(1.0, 19.0, n))
        held = y > 19.5
        mean = np.where(held, y + rng.uniform(0.0, 40.0, n), y + rng.normal(0.0, 2.5, n))
        std = rng.uniform(0.5, 3.0, n)
        z = (DELTA_N - mean) / std
        p = 0.5 * (1 + np.vectorize(math.erf)(z / math.sqrt(2)))
        actual = (y <= DELTA_N) & ~held
        for i in range(n):
            run = runs[i % len(runs)]
            predictions.append({"split": split, "run_id": run["run_id"], "frame_index": i % FRAMES,
                                "f_max_n": float(y[i]), "f_pred_n": float(mean[i]), "f_std_n": float(std[i]),
                                "lo95_n": float(mean[i] - 1.96 * std[i]),
                                "hi95_n": float(mean[i] + 1.96 * std[i]),
                                "residual_n": float(max(y[i] - mean[i], 0.0) if held[i] else y[i] - mean[i]),
                                "p_pushable": float(p[i]), "held": bool(held[i])})
        metrics += [{"split": split, "metric": name, "recomputed": float(rng.random()), "model_file": None}
                    for name in ("n_test", "rmse", "mae", "coverage_68", "coverage_95", "accuracy")]
        for a_name, a in (("pushable", actual), ("not_pushable", ~actual)):
            confusion += [{"split": split, "actual": a_name, "predicted": p_name, "n": int(np.sum(a & q))}
                          for p_name, q in (("pushable", p >= 0.5), ("not_pushable", p < 0.5))]
        for lo, hi in calibration_bins(p, 10, 20):
            m = (p >= lo) & ((p < hi) | (hi >= 1.0))
            k, nn = int(actual[m].sum()), int(m.sum())
            ci = wilson_interval(k, nn)
            calibration.append({"split": split, "bin_lo": lo, "bin_hi": hi, "n": nn, "n_pushable": k,
                                "mean_p": float(p[m].mean()), "observed_pushable": k / nn, "ci95_lo": ci[0],
                                "ci95_hi": ci[1]})
    columns = tuple(predictions[0])
    return Section(
        "quality",
        "Model quality of a demo-sized fit.",
        (
            DataTable.from_records("metrics", ("split", "metric", "recomputed", "model_file"), metrics),
            DataTable.from_records("confusion", ("split", "actual", "predicted", "n"), confusion),
            DataTable.from_records("calibration", tuple(calibration[0]), calibration),
            DataTable.from_records("predictions", columns, predictions),
        ),
        facts={"delta_n": DELTA_N},
    )


def _frames(rng: np.random.Generator, runs: list[dict[str, Any]]) -> pa.Table:
    """The dataset table of the valid runs: FRAMES frames each, the robot approaching from 2.8 to
    0.8 m ahead, volume and theta as the demo perceives them."""
    rows = []
    for r in (r for r in runs if r["valid"]):
        slope = {"downhill": 1.35, "flat": 1.5708, "uphill": 1.79}[r["terrain"]]
        rows += [{"run_id": r["run_id"], "topic": "/camera/points", "frame_index": j,
                  "stamp_ns": 1_700_000_000_000_000_000 + j * 200_000_000, "cx": 2.8 - 0.1 * j,
                  "cy": rng.normal(0.0, 0.005),
                  "volume_m3": TRUE_VOLUME_M3[r["rock"]] * rng.lognormal(0.2, 0.25),
                  "shape_score": rng.uniform(0.05, 0.18), "theta_rad": rng.normal(slope, 0.05),
                  "g": rng.uniform(0.2, 0.4), "terrain": r["terrain"], "rock": r["rock"],
                  "outcome": r["outcome"], "f_max_n": r["f_max_n"]} for j in range(FRAMES)]
    return pa.Table.from_pylist(rows)


def demo_like_context() -> ReportContext:
    """The demo-sized context (deterministic)."""
    rng = np.random.default_rng(0)
    runs = _runs(rng)
    by = [{"terrain": t, "rock": k, "n_runs": 5, "n_frames": 5 * FRAMES} for t in TERRAINS for k in ROCKS]
    status = [{"status": "labelled", "n_runs": 86}, {"status": "unlabelled", "n_runs": 3},
              {"status": "invalid", "n_runs": 1}]
    health = [{"health": "ok", "n_runs": 90, "n_messages_read": 9000, "n_messages_announced": 9000,
               "n_runs_announcing": 90}]
    configs = [{"features_config_hash": "feedfacefeedface", "n_runs": 90}]
    frames = {r["run_id"]: FRAMES for r in runs}
    targets_theta, targets_volume = [], []
    for r in runs:
        if not r["valid"]:
            continue
        slope = {"downhill": 1.35, "flat": 1.5708, "uphill": 1.79}[r["terrain"]]
        for j in range(FRAMES):
            targets_theta.append({"run_id": r["run_id"], "frame_index": j, "value": rng.normal(slope, 0.05),
                                  "grp": r["terrain"]})
            v = TRUE_VOLUME_M3[r["rock"]] * rng.lognormal(0.2, 0.25)
            targets_volume.append({"run_id": r["run_id"], "frame_index": j, "value": v, "grp": r["rock"]})
    traces = []
    chosen = runs[:12]
    for r in chosen:
        t = np.arange(0, 10_000_000_000, 20_000_000, dtype=np.int64)
        f = 4.3 + np.clip((t - 6e9) / 3e8, 0, 1) * r["f_max_n"] + rng.normal(0, 0.2, t.size)
        events = [{"run_id": r["run_id"], "event": 0, "onset_ns": 6_000_000_000, "peak_ns": 8_000_000_000,
                   "end_ns": 9_800_000_000, "f_max_n": r["f_max_n"]}]
        traces.append(run_trace(r["run_id"], t, f, events, 400))
    names = {r["run_id"]: r["name"] for r in runs}
    counts = []
    for t in TERRAINS:
        for k in ROCKS:
            s, p, o = (int(x) for x in rng.multinomial(105, rng.dirichlet((1.0, 1.0, 1.0))))
            counts.append({"terrain": t, "rock": k, "n_runs": 5, "S": s, "P": p, "O": o})
    per_run = [{"run_id": r["run_id"], "vpp_class": "SPO"[i % 3], "n": FRAMES} for i, r in enumerate(runs)]
    replays = [{"run_id": r["run_id"], "params_hash": "p1", "status": "ok", "rmse_n": 1.0 + i / 10}
               for i, r in enumerate(runs[:12])]
    replay_pick = choose_replays(replays, 12)
    samples = {r["run_id"]: [{"stamp_ns": i * 10_000_000, "f_log_n": min(i / 20, 1) * r["f_max_n"],
                              "f_sim_n": min(i / 22, 1) * r["f_max_n"]} for i in range(300)]
               for r in runs[:12]}
    model = _Model()
    model.run_ids = tuple(r["run_id"] for r in runs if r["valid"])[:87]
    dependency = DependencyInputs(_frames(rng, runs), tuple(r["run_id"] for r in runs), names)
    sections = (
        campaign_section(by, status, health, configs, "feedfacefeedface"),
        force_section(runs, True, frames, "0123456789abcdef", DELTA_N),
        dependency_section(model, inputs=dependency, delta_n=DELTA_N),  # type: ignore[arg-type]
        slope_section(targets_theta, True, "feedfacefeedface"),
        volume_section(targets_volume, True, "feedfacefeedface", TRUE_VOLUME_M3),
        traces_section([r["run_id"] for r in runs], traces, trace_points=400, max_traces=12, names=names),
        _quality(rng, runs),
        vpp_section(counts, per_run, runs, "feedfacefeedface", DELTA_N),
        replay_section(replays, replay_pick, samples, trace_points=400, max_traces=12, names=names),
    )
    return ReportContext("Pushability campaign report", "demo-like", "all runs", 90, 90 * FRAMES,
                         "2025-01-01 00:00:00 UTC", DELTA_N, sections, {"store": "/nowhere/demo-like"})
