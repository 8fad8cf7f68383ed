"""The report scores perception against the simulator's truth: each run's true outcome comes from its
outcome label, else the truth sidecar beside its bag, else the push detector's guess; the volume
section measures the box volume against the sidecars' true volumes; the claims section tests the
study's claims on the store."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pyarrow as pa
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "report"))

from knownstore import KNOWN, PUSH_HASH, label_runs, write_known_run

from workbench.app import reportdata
from workbench.app.report import build_context
from workbench.store import LabelChange, Store

TRUTH = {"run_a": (True, 0.008), "run_b": (True, 0.008), "run_c": (False, 0.02), "run_d": (True, 0.008)}
"""Run -> (moved, true volume m³) of its sidecar; run_e and run_g have none."""


@pytest.fixture(scope="module")
def truth_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("truth") / "store"
    store = Store.open(root, create=True)
    bags = root.parent / "bags"
    bags.mkdir()
    for i, run in enumerate(KNOWN):
        write_known_run(store, run, seed=i + 1, source_dir=str(bags))
        if run.run_id in TRUTH:
            moved, volume = TRUTH[run.run_id]
            (bags / f"{run.run_id}.truth.json").write_text(json.dumps({"moved": moved, "volume_m3": volume}))
    label_runs(store, KNOWN)
    store.labels.write([LabelChange("run_d", "outcome", "not_moved")], author="a person", source="test")
    return root


def test_the_outcome_is_the_label_else_the_truth_sidecar_else_the_push_detectors_guess(truth_store):
    store = Store.open(truth_store, readonly=True)
    con = store.connect()
    try:
        con.register("sel", pa.table({"run_id": pa.array([r.run_id for r in KNOWN], pa.string())}))
        found = {r["run_id"]: r for r in reportdata.run_outcomes(con, PUSH_HASH)}
    finally:
        con.close()
    assert (found["run_a"]["outcome"], found["run_a"]["outcome_source"]) == ("moved", "truth")
    assert (found["run_c"]["outcome"], found["run_c"]["outcome_source"]) == ("not_moved", "truth")
    assert (found["run_d"]["outcome"], found["run_d"]["outcome_source"]) == ("not_moved", "labels")
    assert found["run_d"]["label_author"] == "a person"
    assert (found["run_e"]["outcome"], found["run_e"]["outcome_source"]) == ("moved", "push_guess")
    assert found["run_c"]["f_max_n"] == 25.0
    assert found["run_f"]["valid"] is False


def test_the_report_scores_vpp_against_the_outcome_measures_the_volume_bias_and_tests_the_claims(truth_store):
    ctx = build_context(truth_store)
    vpp = ctx.section("vpp")
    agree = {(r["vpp_class"], r["outcome"]): r["n_frames"] for r in vpp.table("vpp_agreement").records()}
    assert agree["S", "not_moved"] == 4  # run_c: classed S, and its rock held
    assert agree["P", "not_moved"] == 4  # run_d: classed P, but its label says the rock held
    assert vpp.facts["n_false_pushable"] == 4
    assert "the simulator's truth sidecars for 3 run(s)" in vpp.caption
    assert "the outcome labels for 1 run(s), set by a person" in vpp.caption
    bias = {r["rock"]: r for r in ctx.section("volume").table("volume_bias").records()}
    assert bias["r2"]["true_m3"] == 0.02
    assert bias["r2"]["ratio"] == pytest.approx(0.030 / 0.02, rel=0.05)
    claims = ctx.section("claims")
    assert claims.missing is None
    rows = {r["claim"]: r for r in claims.table("claims").records()}
    assert len(rows) == 11
    assert rows["the force grows with volume"]["default_value"] is not None
    assert rows["the force grows with volume"]["study_value"] is not None
    volume_order = rows["perceived volume ranks the rocks as their true volumes do"]
    assert volume_order["default_value"] is None  # 2 rocks with a true volume: no rank order
