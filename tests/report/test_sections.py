"""The report sections computed from small hand-made tables: the numbers they show are the tables'."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pyarrow as pa
import pytest

from workbench.analysis import FitConfig, matrices, split_indices
from workbench.analysis.evaluate import evaluate_split, predict_split
from workbench.report import (
    NO_FEATURES,
    NO_LABELS,
    NO_MODEL,
    NO_PUSH,
    QualityInputs,
    RunTrace,
    StageOutputs,
    campaign_section,
    choose_replays,
    choose_trace_runs,
    dependency_section,
    find_skipped,
    force_section,
    format_number,
    merge_skipped,
    quality_section,
    replay_section,
    run_trace,
    slope_section,
    traces_section,
    volume_section,
    vpp_section,
)
from workbench.report.quality import calibration_bins, wilson_interval


def f_max_row(run: str, terrain: str | None, rock: str | None, f: float, valid: bool = True) -> dict:
    return {"run_id": run, "terrain": terrain, "rock": rock, "valid": valid, "f_max_n": f}


RUNS = [
    f_max_row("a", "flat", "r1", 10.0),
    f_max_row("b", "flat", "r1", 12.0),
    f_max_row("c", "flat", "r2", 25.0),
    f_max_row("d", "uphill", "r1", 40.0, valid=False),
    f_max_row("e", None, None, 30.0),
]


def test_the_campaign_section_fills_in_missing_label_statuses_and_sums_the_health_counts():
    by = [{"terrain": "flat", "rock": "r1", "n_runs": 2, "n_frames": 8},
          {"terrain": "(unset)", "rock": "(unset)", "n_runs": 1, "n_frames": None}]
    status = [{"status": "labelled", "n_runs": 2}, {"status": "unlabelled", "n_runs": 1}]
    health = [{"health": "damaged", "n_runs": 1, "n_messages_read": 5, "n_messages_announced": 6,
               "n_runs_announcing": 1},
              {"health": "ok", "n_runs": 2, "n_messages_read": 7, "n_messages_announced": None,
               "n_runs_announcing": 0}]
    configs = [{"features_config_hash": "abc", "n_runs": 3}]
    s = campaign_section(by, status, health, configs, "abc")
    coverage = {r["status"]: r["n_runs"] for r in s.table("label_coverage").records()}
    assert coverage == {"labelled": 2, "unlabelled": 1, "invalid": 0}
    assert s.facts == {"n_damaged": 1, "n_messages_read": 12, "n_messages_announced": 6}
    assert s.caption.startswith("3 runs and 8 point-cloud frames")
    assert "Feature config in use: abc." in s.caption


def test_the_force_section_groups_valid_labelled_runs_and_counts_their_frames():
    s = force_section(RUNS, True, {"a": 4, "b": 3, "c": None, "d": 9, "e": 9}, "pushhash", 20.0)
    stats = {(r["terrain"], r["rock"]): r for r in s.table("force_by_terrain_rock").records()}
    assert set(stats) == {("flat", "r1"), ("flat", "r2")}
    assert stats["flat", "r1"]["mean_f_max_n"] == 11.0
    assert stats["flat", "r1"]["std_f_max_n"] == pytest.approx(math.sqrt(2.0))
    assert math.isnan(stats["flat", "r2"]["std_f_max_n"])  # one run: no sample std
    assert "over 3 valid labelled runs (7 frames) in 2 terrain × rock groups" in s.caption
    assert "2 run(s) with push events but no valid terrain and rock label" in s.caption
    assert s.table("run_f_max").n_rows == len(RUNS)


def test_the_force_section_says_what_is_missing():
    assert force_section([], True, {}, None, 20.0).missing == NO_PUSH
    assert force_section(RUNS, False, {}, "h", 20.0).missing == NO_LABELS
    assert "no valid run" in str(force_section(RUNS[3:], True, {}, "h", 20.0).missing)


def target(run: str, frame: int, value: float | None, grp: str) -> dict:
    return {"run_id": run, "frame_index": frame, "value": value, "grp": grp}


def test_the_slope_section_keeps_running_means_and_stds_in_row_order_and_skips_nan_values():
    rows = [target("a", 0, 1.0, "flat"), target("a", 1, None, "flat"), target("b", 0, 3.0, "flat"),
            target("c", 0, 1.2, "uphill")]
    s = slope_section(rows, True, "fh")
    running = s.table("theta_running").records()
    assert [r["running_mean_rad"] for r in running[:3]] == [1.0, 1.0, 2.0]
    assert math.isnan(running[0]["running_std_rad"])
    assert running[2]["running_std_rad"] == pytest.approx(np.std([1.0, 3.0], ddof=1))
    summary = {r["terrain"]: r for r in s.table("theta_summary").records()}
    assert summary["flat"]["n_frames"] == 3
    assert summary["flat"]["n_runs"] == 2
    assert summary["flat"]["mean_rad"] == 2.0
    assert "over 4 frames of 3 valid runs" in s.caption


def test_the_volume_section_orders_rocks_by_their_true_volume_never_by_their_estimate():
    # the estimate of "a" is the largest, its true volume the smallest
    rows = [target("r1", 0, 0.001, "b"), target("r2", 0, 0.03, "a"), target("r3", 0, 0.01, "c"),
            target("r3", 1, 0.02, "c")]
    s = volume_section(rows, True, "fh", {"a": 0.001, "b": 0.002, "c": 0.02})
    summary = s.table("volume_summary").records()
    assert [r["rock"] for r in summary] == ["a", "b", "c"]
    assert [r["true_m3"] for r in summary] == [0.001, 0.002, 0.02]
    assert [r["rock"] for r in s.table("volume_running").records()] == ["a", "b", "c", "c"]
    assert "ordered by their true volume" in s.caption
    assert "log axis" in s.caption
    partial = volume_section(rows, True, "fh", {"c": 0.02})  # known ones first, then by name
    assert [r["rock"] for r in partial.table("volume_summary").records()] == ["c", "a", "b"]
    unknown = volume_section(rows, True, "fh")
    assert [r["rock"] for r in unknown.table("volume_summary").records()] == ["a", "b", "c"]
    assert "ordered by name" in unknown.caption
    assert [r["true_m3"] for r in unknown.table("volume_summary").records()] == [None] * 3


def test_a_volume_of_zero_or_less_is_counted_as_not_drawn_on_the_log_axis():
    rows = [target("r1", 0, 0.0, "a"), target("r1", 1, 0.01, "a")]
    assert "1 frame(s) with V ≤ 0 cannot be drawn" in volume_section(rows, True, "fh").caption


def test_the_perception_sections_say_what_is_missing():
    assert slope_section([], False, None).missing == NO_FEATURES
    assert volume_section([], False, "fh").missing == NO_LABELS
    assert "target obstacle" in str(slope_section([], True, "fh").missing)


def test_the_vpp_section_scores_each_valid_runs_frames_against_its_true_outcome():
    counts = [{"terrain": "flat", "rock": "r1", "n_runs": 2, "S": 1, "P": 4, "O": 0}]
    outcomes = {"a": "moved", "b": None, "c": "not_moved", "d": "moved"}
    runs = [{**r, "outcome": outcomes.get(r["run_id"]), "outcome_source": "truth"} for r in RUNS]
    per_run = [{"run_id": "a", "vpp_class": "P", "n": 3},  # moved: agrees
               {"run_id": "c", "vpp_class": "S", "n": 1},  # held: agrees
               {"run_id": "c", "vpp_class": "P", "n": 1},  # held: a false pushable
               {"run_id": "b", "vpp_class": "S", "n": 2},  # no outcome: not scored
               {"run_id": "d", "vpp_class": "P", "n": 5}]  # invalid run: not counted
    s = vpp_section(counts, per_run, runs, "fh", 20.0)
    agree = {(r["vpp_class"], r["outcome"]): r["n_frames"] for r in s.table("vpp_agreement").records()}
    assert (agree["P", "moved"], agree["S", "not_moved"], agree["P", "not_moved"], agree["S", "unknown"]) == (
        3, 1, 1, 2)
    assert s.facts["agreement"] == pytest.approx(4 / 5)
    assert s.facts["n_false_pushable"] == 1
    assert "in 5 frames of 2 runs" in s.caption
    assert "the simulator's truth sidecars for 2 run(s)" in s.caption
    assert "no outcome for 1 run(s)" in s.caption
    assert vpp_section([], [], [], "fh", 20.0).missing == "no target obstacle in the selected runs"


def test_trace_runs_with_push_events_come_first_and_are_capped():
    assert choose_trace_runs(["a", "b", "c", "d"], {"c", "d"}, 3) == ["c", "d", "a"]


def test_a_run_trace_is_thinned_and_its_events_get_the_drawn_peak_force():
    t = np.arange(10, dtype=np.int64) * 1_000_000_000
    f = np.arange(10, dtype=np.float64)
    events = [{"run_id": "a", "event": 0, "onset_ns": 2_000_000_000, "peak_ns": 4_000_000_000,
               "end_ns": 6_000_000_000, "f_max_n": 3.5},
              {"run_id": "b", "event": 0, "onset_ns": 0, "peak_ns": 0, "end_ns": 0, "f_max_n": 1.0}]
    tr = run_trace("a", t, f, events, trace_points=4)
    assert [r["t_s"] for r in tr.trace_rows] == [0.0, 3.0, 6.0, 9.0]
    assert tr.n_samples == 10
    assert tr.event_rows == ({"run_id": "a", "event": 0, "onset_s": 2.0, "peak_s": 4.0, "end_s": 6.0,
                              "peak_force_n": 4.0, "f_max_n": 3.5},)
    s = traces_section(["a", "b"], [tr], trace_points=4, max_traces=12)
    assert s.table("traces").n_rows == 4
    assert "of 1 of 2 runs with wrench data (10 samples" in s.caption
    assert "no wrench samples" in str(traces_section([], [], trace_points=4, max_traces=1).missing)
    assert isinstance(tr, RunTrace)


def replay(run: str, params: str, status: str, rmse: float) -> dict:
    return {"run_id": run, "params_hash": params, "status": status, "rmse_n": rmse}


def test_the_replay_section_draws_the_first_compared_replay_of_each_run():
    rows = [replay("a", "p1", "failed", math.nan), replay("a", "p2", "ok", 1.0), replay("a", "p3", "ok", 2.0),
            replay("b", "p1", "ok", 3.0)]
    chosen = choose_replays(rows, 5)
    assert chosen == [("a", "p2"), ("b", "p1")]
    samples = {"a": [{"stamp_ns": 10**9 * i, "f_log_n": 1.0, "f_sim_n": 2.0} for i in range(5)]}
    s = replay_section(rows, chosen, samples, trace_points=2, max_traces=5)
    assert [r["t_s"] for r in s.table("replay_traces").records()] == [0.0, 3.0]
    assert "4 replay(s) of 2 runs, 3 compared" in s.caption
    assert "median RMSE 2 N" in s.caption
    assert s.missing is None
    assert "no replay compared" in str(replay_section(rows[:1], [], {}, trace_points=2, max_traces=5).missing)


def test_skipped_runs_are_found_from_the_stage_outputs_and_merged_with_the_given_ones():
    stages = StageOutputs(
        fit_skipped={"a": "fit failed", "zz": "not selected"},
        push_hash="ph", push_done={"b"}, with_force=["a", "b", "c"],
        features_hash="fh", features_done={"a", "b"},
        failed_replays=[("b", "first"), ("b", "second")],
    )
    found = find_skipped(["a", "b", "c"], stages)
    assert found[("a", "fit")] == "fit failed"
    assert ("a", "push_events") not in found  # the fit already says why a has no push events
    assert "push config ph" in found[("c", "push_events")]
    assert "feature config fh" in found[("c", "features")]
    assert found[("b", "replay")] == "first"
    assert ("zz", "fit") not in found
    merged = merge_skipped([("a", "fit", "given")], {("c", "report"): "trace"}, found)
    assert merged[0] == ("a", "fit", "given")
    assert [m[:2] for m in merged] == sorted(m[:2] for m in merged)
    assert find_skipped(["a"], StageOutputs(push_hash="ph", push_done=set(), with_force=["a"])) == {}


def dataset_table(n_runs: int = 6, frames: int = 4, seed: int = 0) -> pa.Table:
    rng = np.random.default_rng(seed)
    n = n_runs * frames
    x = rng.normal(size=(n, 2))
    run = np.repeat([f"run{i}" for i in range(n_runs)], frames)
    y = 15.0 + 4.0 * x[:, 0] - 2.0 * x[:, 1] + rng.normal(scale=0.5, size=n)
    outcome = np.where(np.arange(n) % 7 == 0, "not_moved", "moved")
    return pa.table({"run_id": run, "frame_index": np.tile(np.arange(frames), n_runs), "cx": x[:, 0],
                     "cy": x[:, 1], "f_max_n": y, "outcome": outcome})


class FakeModel:
    model_id = "m1"
    estimator = "censored_bayes"
    p_min = 0.5

    def __init__(self, metrics):
        self.metrics = metrics


def test_the_quality_section_recomputes_what_the_fits_evaluation_scores():
    fit = FitConfig(features=("cx", "cy"), test_size=0.34, seed=3)
    table = dataset_table()
    data = matrices(table, fit.features, fit.target)
    stored = {k: evaluate_split(k, data, fit).as_dict() for k in ("run", "random")}
    s = quality_section(FakeModel({"splits": stored}), QualityInputs(fit, table, 6), delta_n=fit.delta_n,
                        calibration_bins=4, calibration_min_n=1)
    assert s.missing is None
    for m in s.table("metrics").records():
        assert m["recomputed"] == m["model_file"]  # the same split, fit and metrics: the same numbers
    train, test = split_indices("run", data.groups, fit.test_size, fit.seed)
    pred = predict_split(data, fit, train, test)
    rows = [r for r in s.table("predictions").records() if r["split"] == "run"]
    assert [r["f_pred_n"] for r in rows] == pred.mean.tolist()
    assert [r["held"] for r in rows] == pred.censored.tolist()
    conf = [r for r in s.table("confusion").records() if r["split"] == "run"]
    assert sum(int(r["n"]) for r in conf) == test.size
    cal = [r for r in s.table("calibration").records() if r["split"] == "run"]
    assert (cal[0]["bin_lo"], cal[-1]["bin_hi"]) == (0.0, 1.0)
    assert all(int(r["n"]) >= 1 for r in cal)
    assert sum(int(r["n"]) for r in cal) == test.size


def test_the_quality_section_notes_a_split_it_cannot_recompute_and_says_what_is_missing():
    fit = FitConfig(features=("cx", "cy"))
    one_run = dataset_table(n_runs=1)
    s = quality_section(FakeModel({"splits": {"run": {}, "random": {}}}), QualityInputs(fit, one_run, 1),
                        delta_n=20.0, calibration_bins=4)
    assert s.missing is None
    assert any("run split cannot be recomputed" in n for n in s.notes)
    assert quality_section(None, None, delta_n=20.0, calibration_bins=4).missing == NO_MODEL
    assert quality_section(None, None, delta_n=20.0, calibration_bins=4, model_problem="bad").missing == "bad"
    assert "push hash" in str(quality_section(FakeModel({}), None, delta_n=20.0, calibration_bins=4).missing)


def test_calibration_bins_merge_sparse_neighbours_until_each_holds_the_minimum():
    p = np.r_[np.full(30, 0.02), [0.15, 0.25, 0.35, 0.45], np.full(5, 0.55), np.full(40, 0.97)]
    bins = calibration_bins(p, 10, 10)
    assert bins[0] == (0.0, pytest.approx(0.1))
    counts = [int(np.sum((p >= lo) & ((p < hi) | (hi >= 1.0)))) for lo, hi in bins]
    assert sum(counts) == p.size
    assert min(counts) >= 10
    assert bins[-1][1] == 1.0
    assert all(a[1] == pytest.approx(b[0]) for a, b in itertools.pairwise(bins))  # they tile [0, 1]
    assert calibration_bins(p[:5], 10, 10) == [(0.0, 1.0)]  # fewer values than the minimum: one bin
    assert len(calibration_bins(p, 10, 1)) == 7  # every non-empty bin stands (an empty one joins one)


def test_the_wilson_interval_holds_the_share_and_stays_in_zero_one():
    lo, hi = wilson_interval(3, 10)
    assert lo < 0.3 < hi
    assert (lo, hi) == pytest.approx((0.1078, 0.6032), abs=1e-4)
    assert wilson_interval(0, 20)[0] == 0.0
    assert wilson_interval(20, 20)[1] == 1.0
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_the_quality_sections_calibration_table_has_counts_and_intervals():
    fit = FitConfig(features=("cx", "cy"), test_size=0.34, seed=3)
    table = dataset_table(n_runs=12)
    data = matrices(table, fit.features, fit.target)
    stored = {k: evaluate_split(k, data, fit).as_dict() for k in ("run", "random")}
    s = quality_section(FakeModel({"splits": stored}), QualityInputs(fit, table, 12), delta_n=fit.delta_n,
                        calibration_bins=10, calibration_min_n=5)
    for split in ("run", "random"):
        cal = [r for r in s.table("calibration").records() if r["split"] == split]
        assert all(r["n"] >= 5 for r in cal)
        for r in cal:
            assert r["observed_pushable"] == r["n_pushable"] / r["n"]
            assert r["ci95_lo"] <= r["observed_pushable"] <= r["ci95_hi"]
    assert "at least 5 frames" in s.caption


def test_numbers_in_the_text_are_rounded_for_a_reader():
    assert [format_number(v) for v in (-16.369393468795522, 1784.3, 0.000226194671, 20.0, 0.2, 3, None,
                                       math.nan, -0.0)] == ["-16.4", "1784", "0.000226", "20", "0.2", "3",
                                                            "n/a", "n/a", "0"]


def test_the_dependency_caption_rounds_the_intercept():
    from demolike import _Model

    caption = dependency_section(_Model()).caption  # type: ignore[arg-type]
    assert "Intercept -16.4 N." in caption
    assert "16.369" not in caption
