"""The report use case: the CSVs hold exactly the store's numbers; missing data gives messages."""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "report"))

from knownstore import KNOWN, KnownRun, label_runs, make_known_store, write_known_run

from workbench.app.model import fit_model
from workbench.app.report import ReportConfig, build_context, default_report_dir, make_report
from workbench.core import UsageError
from workbench.report import SECTION_TITLES
from workbench.store import Store


@pytest.fixture
def known_store(tmp_path: Path) -> Path:
    return make_known_store(tmp_path / "known")


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_the_force_csv_holds_the_mean_std_and_count_of_run_f_max_per_terrain_and_rock(known_store, tmp_path):
    result = make_report(known_store, tmp_path / "out", fmt="html")
    rows = {
        (r["terrain"], r["rock"]): r for r in read_csv(tmp_path / "out/data/force__force_by_terrain_rock.csv")
    }
    assert set(rows) == {("flat", "r1"), ("flat", "r2"), ("uphill", "r1")}  # invalid and unlabelled left out
    assert float(rows["flat", "r1"]["mean_f_max_n"]) == 11.0
    assert float(rows["flat", "r1"]["std_f_max_n"]) == pytest.approx(math.sqrt(2.0), abs=1e-12)
    assert int(rows["flat", "r1"]["n_runs"]) == 2
    assert float(rows["uphill", "r1"]["mean_f_max_n"]) == 17.0
    assert float(rows["uphill", "r1"]["std_f_max_n"]) == pytest.approx(2 * math.sqrt(2.0), abs=1e-12)
    assert rows["flat", "r2"]["std_f_max_n"] == ""  # one run: no sample std
    assert "5 valid labelled runs" in result.context.section("force").caption


def test_the_campaign_csvs_count_runs_frames_labels_and_ingestion_health(known_store, tmp_path):
    make_report(known_store, tmp_path / "out", fmt="html")
    cov = {
        r["status"]: int(r["n_runs"]) for r in read_csv(tmp_path / "out/data/campaign__label_coverage.csv")
    }
    assert cov == {"labelled": 5, "unlabelled": 1, "invalid": 1}
    by = read_csv(tmp_path / "out/data/campaign__runs_by_terrain_rock.csv")
    assert sum(int(r["n_runs"]) for r in by) == len(KNOWN)
    assert sum(int(r["n_frames"]) for r in by) == 4 * len(KNOWN)
    health = {r["health"]: r for r in read_csv(tmp_path / "out/data/campaign__ingestion_health.csv")}
    assert int(health["damaged"]["n_runs"]) == 1
    assert int(health["ok"]["n_messages_read"]) + int(health["damaged"]["n_messages_read"]) == 7 * (300 + 4)
    assert (
        int(health["ok"]["n_messages_announced"]) + int(health["damaged"]["n_messages_announced"]) == 7 * 305
    )


def test_theta_and_volume_csvs_hold_running_means_and_the_groups_mean_and_std(known_store, tmp_path):
    make_report(known_store, tmp_path / "out", fmt="html")
    flat = [t for r in KNOWN if r.terrain == "flat" and r.valid for t in r.theta_rad]
    summary = {r["terrain"]: r for r in read_csv(tmp_path / "out/data/slope__theta_summary.csv")}
    assert float(summary["flat"]["mean_rad"]) == pytest.approx(np.mean(flat), abs=1e-12)
    assert float(summary["flat"]["std_rad"]) == pytest.approx(np.std(flat, ddof=1), abs=1e-12)
    assert int(summary["flat"]["n_frames"]) == len(flat)
    running = [r for r in read_csv(tmp_path / "out/data/slope__theta_running.csv") if r["terrain"] == "flat"]
    assert [float(r["theta_rad"]) for r in running] == pytest.approx(flat)  # run order, clutter left out
    assert float(running[-1]["running_mean_rad"]) == pytest.approx(np.mean(flat), abs=1e-12)
    assert float(running[2]["running_std_rad"]) == pytest.approx(np.std(flat[:3], ddof=1), abs=1e-12)
    vol = read_csv(tmp_path / "out/data/volume__volume_summary.csv")
    assert [r["rock"] for r in vol] == ["r1", "r2"]  # no simulator truth for these bags: by name
    r2 = [v for r in KNOWN if r.rock == "r2" and r.valid for v in r.volume_m3]
    assert float(vol[1]["mean_m3"]) == pytest.approx(np.mean(r2), abs=1e-15)


def test_the_vpp_csvs_count_classes_and_their_agreement_with_the_true_outcome(known_store, tmp_path):
    result = make_report(known_store, tmp_path / "out", fmt="html")
    counts = {(r["terrain"], r["rock"]): r for r in read_csv(tmp_path / "out/data/vpp__vpp_counts.csv")}
    assert (counts["flat", "r2"]["S"], counts["flat", "r2"]["P"], counts["flat", "r2"]["O"]) == (
        "4",
        "0",
        "0",
    )
    assert counts["flat", "r1"]["P"] == "8"
    agree = {
        (r["vpp_class"], r["outcome"]): int(r["n_frames"])
        for r in read_csv(tmp_path / "out/data/vpp__vpp_agreement.csv")
    }
    # no outcome label nor truth: the push detector's guess, moved for every valid run (a, b, c, d, e, g)
    assert agree["P", "moved"] == 20  # a, b, d, e, g
    assert agree["S", "moved"] == 4  # c: a false static
    assert agree["P", "not_moved"] == 0
    assert result.context.section("vpp").facts["agreement"] == pytest.approx(20 / 24)
    assert "the push detector's guess for 6 run(s)" in result.context.section("vpp").caption


def test_the_coefficient_csv_holds_the_model_files_coefficients(known_store, tmp_path):
    fit = fit_model(known_store, out=tmp_path / "model.pkl")
    result = make_report(known_store, tmp_path / "out", model_path=tmp_path / "model.pkl", fmt="html")
    rows = {r["feature"]: r for r in read_csv(tmp_path / "out/data/dependency__coefficients.csv")}
    coefs = fit.model.metrics["coefficients"]
    assert set(rows) == set(coefs)
    for name, c in coefs.items():
        assert float(rows[name]["coef"]) == c["coef"]
        assert float(rows[name]["std"]) == c["std"]
        assert float(rows[name]["coef_original"]) == c["coef_original"]
        assert float(rows[name]["vif"]) == c["vif"]
        assert rows[name]["collinear"] == str(c["vif"] > 10)
    collinear = [n for n, c in coefs.items() if c["vif"] > 10]
    caption = result.context.section("dependency").caption
    assert ("Hatched bars: collinear" in caption) == bool(collinear)
    assert all(n in caption for n in collinear)
    quality = result.context.section("quality")
    assert quality.missing is None
    metrics = quality.table("metrics").records()
    for m in metrics:  # recomputed on the same runs with the same seed: the model file's numbers
        if m["model_file"] is not None:
            assert m["recomputed"] == pytest.approx(m["model_file"], rel=1e-9, abs=1e-12)
    assert {m["split"] for m in metrics} == {"run", "random"}


def test_an_empty_store_gives_a_report_whose_sections_say_why(tmp_path):
    Store.open(tmp_path / "empty", create=True)
    result = make_report(tmp_path / "empty", tmp_path / "out", fmt="both")
    assert [s.key for s in result.context.sections] == list(SECTION_TITLES)
    assert all(s.missing and "no runs" in s.missing for s in result.context.sections)
    assert result.files.html is not None
    assert "no runs selected" in result.files.html.read_text(encoding="utf-8")
    assert result.files.pdf is not None
    assert result.files.n_pages == 1 + len(SECTION_TITLES)


def test_a_store_without_labels_push_events_or_model_says_what_to_run(tmp_path):
    store = Store.open(tmp_path / "partial", create=True)
    write_known_run(store, KnownRun("only", None, None, 5.0, (1.5,) * 4, (0.01,) * 4), seed=1, push=False)
    ctx = build_context(tmp_path / "partial")
    missing = {s.key: s.missing for s in ctx.sections}
    assert missing["campaign"] is None
    assert "workbench push-events" in str(missing["force"])
    assert "workbench label" in str(missing["slope"])
    assert "--model" in str(missing["dependency"])
    assert "workbench replay" in str(missing["replay"])
    assert missing["traces"] is None  # wrench is there: the trace is drawn without event markers


def test_a_broken_model_file_is_reported_in_the_model_sections(known_store, tmp_path):
    (tmp_path / "bad.pkl").write_bytes(b"not a pickle")
    ctx = build_context(known_store, model_path=tmp_path / "bad.pkl")
    assert "not a workbench model file" in str(ctx.section("quality").missing)


def test_where_and_runs_select_the_runs_the_report_describes(known_store):
    ctx = build_context(known_store, config=ReportConfig(where="l.terrain = 'flat'"))
    assert ctx.n_runs == 3
    assert "where l.terrain = 'flat'" in ctx.selection
    ctx = build_context(known_store, config=ReportConfig(run_ids=("run_a", "run_d")))
    assert ctx.n_runs == 2
    with pytest.raises(UsageError, match="no run 'nope'"):
        build_context(known_store, config=ReportConfig(run_ids=("nope",)))
    with pytest.raises(UsageError, match="--where"):
        build_context(known_store, config=ReportConfig(where="no_such_column = 1"))


def test_the_trace_grid_is_capped_and_states_its_selection_rule(known_store):
    ctx = build_context(known_store, config=ReportConfig(max_traces=3))
    traces = ctx.section("traces")
    assert {r["run_id"] for r in traces.table("traces").records()} == {"run_a", "run_b", "run_c"}
    assert "capped at 3" in traces.caption
    peaks = {r["run_id"]: r["peak_force_n"] for r in traces.table("events").records()}
    assert peaks["run_a"] == pytest.approx(10.0)


def test_the_default_output_folder_is_named_after_the_store(tmp_path):
    assert default_report_dir(tmp_path / "campaign") == Path("reports") / "campaign"


def test_an_unlabelled_store_still_reports_force_as_missing_labels(tmp_path):
    store = Store.open(tmp_path / "nolabels", create=True)
    for i, run in enumerate(KNOWN[:2]):
        write_known_run(store, run, seed=i + 1)
    ctx = build_context(tmp_path / "nolabels")
    assert "no labels" in str(ctx.section("force").missing)
    label_runs(store, KNOWN[:2])
    assert build_context(tmp_path / "nolabels").section("force").missing is None


def test_the_force_caption_says_what_the_limit_is_and_how_many_runs_read_above_it(known_store, tmp_path):
    ctx = build_context(known_store)
    force = ctx.section("force")
    # run_c (flat, r2) peaks at 25 N, above the 20 N limit; the known labels carry no outcome
    assert "the arm's limit on the force along the push direction" in force.caption
    assert "whole tared force vector" in force.caption
    assert "1 of 5 runs read above δ (up to 25 N); 0 of them held, 1 without an outcome label." in (
        force.caption)
    rows = {(r["terrain"], r["rock"]): r for r in force.table("force_by_terrain_rock").records()}
    assert [r["n_held"] for r in rows.values()] == [0, 0, 0]
    names = {r["run_id"]: r["name"] for r in force.table("run_f_max").records()}
    assert names["run_a"] == "run_a.mcap"


def test_held_runs_are_counted_per_group_from_the_outcome_labels(known_store):
    from workbench.store import LabelChange

    change = LabelChange("run_c", "outcome", "not_moved")
    Store.open(known_store).labels.write([change], author="t", source="t")
    force = build_context(known_store).section("force")
    rows = {(r["terrain"], r["rock"]): r for r in force.table("force_by_terrain_rock").records()}
    assert rows["flat", "r2"]["n_held"] == 1
    assert "1 of 5 runs read above δ (up to 25 N); 1 of them held." in force.caption


def test_rocks_are_ordered_by_the_true_volume_of_the_simulators_sidecars(tmp_path):
    store = Store.open(tmp_path / "truth", create=True)
    bags = tmp_path / "bags"
    bags.mkdir()
    truth = {"r1": 0.05, "r2": 0.001}  # the reverse of the estimates' order (r1 ~0.011 m3, r2 ~0.030 m3)
    runs = [r for r in KNOWN if r.rock is not None and r.valid]
    for i, run in enumerate(runs):
        write_known_run(store, run, seed=i + 1, source_dir=str(bags))
        (bags / f"{run.run_id}.truth.json").write_text(json.dumps({"volume_m3": truth[run.rock]}))
    label_runs(store, runs)
    summary = build_context(tmp_path / "truth").section("volume").table("volume_summary").records()
    assert [(r["rock"], r["true_m3"]) for r in summary] == [("r2", 0.001), ("r1", 0.05)]
