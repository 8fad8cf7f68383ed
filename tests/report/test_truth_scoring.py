"""Perception scored against the simulator's truth: the VPP classes against the run's true outcome (a
frame classed pushable whose rock held is a false pushable) and the box volume against the true
volume of each rock."""

from __future__ import annotations

import math

import pytest

from workbench.report import section_figures, volume_section, vpp_section
from workbench.report.sections import ELLIPSOID_BOX_FILL, volume_bias


def run(run_id: str, terrain: str, rock: str, outcome: str | None, source: str = "labels",
        valid: bool = True) -> dict:
    return {"run_id": run_id, "terrain": terrain, "rock": rock, "valid": valid, "outcome": outcome,
            "outcome_source": source, "label_author": "workbench-sim" if source == "labels" else None}


RUNS = [run("a", "uphill", "rock2", "not_moved"), run("b", "uphill", "rock2", "not_moved"),
        run("c", "flat", "rock4", "moved"), run("d", "flat", "rock0", "not_moved"),
        run("e", "flat", "rock4", "moved", source="push_guess"),
        run("f", "flat", "rock4", "moved", valid=False)]
PER_RUN = [{"run_id": "a", "vpp_class": "P", "n": 7}, {"run_id": "a", "vpp_class": "S", "n": 3},
           {"run_id": "b", "vpp_class": "O", "n": 2}, {"run_id": "b", "vpp_class": "P", "n": 8},
           {"run_id": "c", "vpp_class": "P", "n": 6}, {"run_id": "c", "vpp_class": "S", "n": 4},
           {"run_id": "d", "vpp_class": "S", "n": 10}, {"run_id": "e", "vpp_class": "O", "n": 10},
           {"run_id": "f", "vpp_class": "S", "n": 10}]
COUNTS = [{"terrain": "uphill", "rock": "rock2", "n_runs": 2, "S": 3, "P": 15, "O": 2},
          {"terrain": "flat", "rock": "rock4", "n_runs": 3, "S": 14, "P": 6, "O": 10},
          {"terrain": "flat", "rock": "rock0", "n_runs": 1, "S": 10, "P": 0, "O": 0}]


def test_a_frame_classed_pushable_whose_rock_held_is_a_false_pushable():
    s = vpp_section(COUNTS, PER_RUN, RUNS, "fh", 20.0)
    agree = {(r["vpp_class"], r["outcome"]): r for r in s.table("vpp_agreement").records()}
    assert agree["P", "not_moved"]["n_frames"] == 15  # run a (7) and b (8): their rock held
    assert agree["P", "not_moved"]["agrees"] is False
    assert agree["O", "not_moved"]["n_frames"] == 2
    assert agree["S", "not_moved"]["n_frames"] == 13
    assert agree["S", "moved"]["n_frames"] == 4  # run c: a false static
    assert agree["O", "moved"]["n_frames"] == 10  # run e; run f is invalid
    assert s.facts["n_false_pushable"] == 17
    assert s.facts["n_false_static"] == 4
    assert s.facts["agreement"] == pytest.approx((13 + 6 + 10) / (17 + 4 + 13 + 6 + 10))
    errors = {(r["terrain"], r["rock"]): r for r in s.table("vpp_errors").records()}
    assert errors["uphill", "rock2"]["false_pushable_frames"] == 17
    assert errors["uphill", "rock2"]["n_held"] == 2
    assert errors["flat", "rock4"]["false_static_frames"] == 4
    assert "False pushable (P or O, the rock held): 17 frames (most in uphill · rock2: 17)" in s.caption


def test_the_vpp_caption_says_where_the_outcomes_came_from():
    s = vpp_section(COUNTS, PER_RUN, RUNS, "fh", 20.0)
    assert "the outcome labels for 4 run(s), set by workbench-sim" in s.caption
    assert "simulator's truth" in s.caption
    assert "the push detector's guess for 1 run(s)" in s.caption
    assert "peak" not in s.table("vpp_agreement").columns


def test_runs_without_an_outcome_are_counted_apart_and_not_scored():
    runs = [dict(r, outcome=None) if r["run_id"] == "c" else r for r in RUNS]
    s = vpp_section(COUNTS, PER_RUN, runs, "fh", 20.0)
    agree = {(r["vpp_class"], r["outcome"]): r for r in s.table("vpp_agreement").records()}
    assert agree["P", "unknown"]["n_frames"] == 6
    assert agree["P", "unknown"]["agrees"] is None
    assert s.facts["n_false_static"] == 0
    assert "no outcome for 1 run(s)" in s.caption
    [fig] = section_figures(s)
    ax = fig.figure.get_axes()[1]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["moved", "held", "unknown"]


def frames(rock: str, run_id: str, values: list[float]) -> list[dict]:
    return [{"run_id": run_id, "frame_index": i, "value": v, "grp": rock} for i, v in enumerate(values)]


def test_the_volume_bias_is_the_median_box_volume_over_the_true_volume_per_rock():
    targets = (frames("big", "r1", [0.020, 0.018, 0.022]) + frames("big", "r2", [0.030, 0.028, 0.032])
               + frames("small", "r3", [0.0011, 0.0009, 0.0010]) + frames("other", "r4", [0.5]))
    truth = {"big": 0.0125, "small": 0.001}
    bias = {r["rock"]: r for r in volume_bias(targets, truth)}
    assert set(bias) == {"big", "small"}  # no truth: no bias
    assert bias["big"]["median_m3"] == pytest.approx(0.025)
    assert bias["big"]["ratio"] == pytest.approx(2.0)
    assert bias["big"]["run_ratio_min"] == pytest.approx(0.020 / 0.0125)
    assert bias["big"]["run_ratio_max"] == pytest.approx(0.030 / 0.0125)
    assert bias["small"]["ratio"] == pytest.approx(1.0)
    s = volume_section(targets, True, "fh", truth)
    assert s.table("volume_bias").records()[0]["rock"] == "small"  # smallest rock first
    assert s.facts["max_ratio"] == pytest.approx(2.0)
    assert "the largest rock (big) reads 2 times its volume" in s.caption
    assert f"an ellipsoid fills π/6 ≈ {ELLIPSOID_BOX_FILL:.2f} of its box" in s.caption
    assert math.isclose(ELLIPSOID_BOX_FILL, 0.5236, abs_tol=1e-4)


def test_without_truth_the_volume_section_has_no_bias_table():
    s = volume_section(frames("big", "r1", [0.02]), True, "fh", {})
    assert [t.name for t in s.tables] == ["volume_summary", "volume_running"]
    assert s.facts["max_ratio"] is None
