"""The learning stage end to end: push events from stored force streams, the dataset, fit, predict,
through the use cases and the commands (on synthetic stores, a simulated campaign and the real ATI
recording)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from workbench.cli.cmdline import Group
from workbench.cli.testing import CliRunner

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "analysis"))

from pushdata import (
    FEATURES_HASH,
    T0_NS,
    linear_campaign,
    store_campaign,
    write_obstacles,
    write_run,
)

from workbench.analysis import DatasetConfig, FitConfig, load_model
from workbench.app.model import (
    ModelSetup,
    collinearity_note,
    fit_model,
    load_model_configs,
    make_dataset,
    predict,
    prepare_dataset,
)
from workbench.app.push import compute_push_events
from workbench.cli.cmd_model import register
from workbench.core.errors import AnalysisError, UsageError
from workbench.store import Store

REALBAGS = Path(__file__).resolve().parents[2] / ".." / "shared" / "realbags"


@pytest.fixture(scope="module")
def campaign_store(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[str], np.ndarray]:
    root = tmp_path_factory.mktemp("model") / "store"
    campaign = linear_campaign(24, 3, seed=21, noise_n=0.5)
    _store, ids = store_campaign(root, campaign, wrench=True)
    return root, ids, campaign.f_max_n


def test_push_events_are_computed_once_per_config_and_give_each_runs_f_max(campaign_store) -> None:
    root, ids, f_max = campaign_store
    first = compute_push_events(root, run_ids=ids[:3])
    assert [r.status for r in first] == ["computed"] * 3
    assert [r.n_events for r in first] == [1, 1, 1]
    for res, truth in zip(first, f_max[:3], strict=True):
        assert res.f_max_n == pytest.approx(truth, rel=0.02)
    again = compute_push_events(root, run_ids=ids[:3])
    assert [r.status for r in again] == ["exists"] * 3
    assert [r.f_max_n for r in again] == [r.f_max_n for r in first]
    rows = Store.open(root).query("SELECT run_id, event, topic, outcome_guess FROM push_events "
                                  f"WHERE config_hash = '{first[0].config_hash}' ORDER BY run_id").to_pylist()
    assert [r["run_id"] for r in rows] == ids[:3]


def test_runs_without_force_data_or_with_a_flat_sensor_get_health_warnings(tmp_path: Path) -> None:
    store = Store.open(tmp_path / "s", create=True)
    write_run(store, "no-wrench", "/d/a.bag", wrench=None)
    stamps = T0_NS + np.arange(500, dtype=np.int64) * 10_000_000
    write_run(store, "flat", "/d/b.bag", wrench=(stamps, np.zeros((500, 3))))
    res = {r.run_id: r for r in compute_push_events(tmp_path / "s")}
    assert res["no-wrench"].n_events == 0
    assert "no wrench topic" in res["no-wrench"].warnings[0]
    assert any("flat force signal" in w for w in res["flat"].warnings)
    assert res["flat"].f_max_n is None
    again = {r.run_id: r for r in compute_push_events(tmp_path / "s")}
    assert again["flat"].warnings == res["flat"].warnings  # kept in the unit's provenance


def test_the_dataset_fit_and_predict_use_cases_work_on_a_store(campaign_store, tmp_path: Path) -> None:
    root, ids, f_max = campaign_store
    ds = make_dataset(root)
    assert ds.n_runs == 24
    assert ds.n_rows == 72
    got = {r["run_id"]: r["f_max_n"] for r in ds.table.to_pylist()}
    assert [got[i] for i in ids] == pytest.approx(f_max.tolist(), rel=0.02, abs=0.1)
    setup = ModelSetup(DatasetConfig(), FitConfig(cv_folds=3))
    res = fit_model(root, setup, tmp_path / "model.pkl")
    assert res.evaluation.headline.shared_runs == 0
    # the synthetic pushes ramp past the arm's 20 N limit and hold, so the detector reads every run as
    # held: every target is a lower bound, R2 has no exact target to measure (and says so), the errors
    # are the shortfalls below the bounds
    assert res.evaluation.headline.metrics["mae"] < 2.0
    assert math.isnan(res.evaluation.headline.metrics["r2"])
    assert "lower bounds" in res.evaluation.headline.unavailable["r2"]
    model = load_model(tmp_path / "model.pkl")
    assert model.model_id == res.model.model_id
    assert model.run_ids == tuple(ids)
    assert model.features_hash == FEATURES_HASH
    assert {"workbench", "scikit-learn", "numpy"} <= set(model.versions)
    assert model.metrics["split"] == "run"
    pred = predict(root, tmp_path / "model.pkl", run_ids=ids[:2])
    assert pred.table.num_rows == 6
    assert set(pred.table.column("decision").to_pylist()) <= {"pushable", "not_pushable", "override"}
    stored = Store.open(root).query("SELECT run_id, count(*) AS n, any_value(model_id) AS m FROM predictions "
                                    "GROUP BY ALL ORDER BY run_id").to_pylist()
    assert stored == [{"run_id": ids[0], "n": 3, "m": model.model_id}, {"run_id": ids[1], "n": 3,
                                                                         "m": model.model_id}]
    predict(root, tmp_path / "model.pkl", run_ids=ids[:1])  # scoring again replaces, never duplicates
    again = Store.open(root).query(f"SELECT count(*) AS n FROM predictions WHERE run_id = '{ids[0]}'")
    assert again.to_pylist() == [{"n": 3}]


def test_predict_needs_something_to_score_and_refuses_other_feature_configs(campaign_store,
                                                                         tmp_path: Path) -> None:
    root, _ids, _f = campaign_store
    fit_model(root, ModelSetup(model=FitConfig(cv_folds=0)), tmp_path / "m.pkl")
    with pytest.raises(UsageError):
        predict(root, tmp_path / "m.pkl")
    with pytest.raises(UsageError, match="no run 'nope'"):
        predict(root, tmp_path / "m.pkl", run_ids=["nope"])
    other = tmp_path / "other"
    store, other_ids = store_campaign(other, linear_campaign(2, 2, seed=4))
    write_obstacles(store, other_ids[0], linear_campaign(1, 2, seed=5).frame_features[0],
                    features_hash="1111111111111111")
    store.delete_run(other_ids[0], FEATURES_HASH)
    with pytest.raises(AnalysisError, match="computed with feature config '1111111111111111'"):
        predict(other, tmp_path / "m.pkl", run_ids=[other_ids[0]], store_predictions=False)


def test_runs_with_and_without_a_target_are_scored_together(campaign_store, tmp_path: Path) -> None:
    # A run with nothing to score used to give a table of another schema, and concatenating it with
    # the scored runs' rows raised ArrowInvalid (a traceback from `workbench predict --runs A B`).
    root, _ids, _f = campaign_store
    fit_model(root, ModelSetup(model=FitConfig(cv_folds=0)), tmp_path / "m.pkl")
    store, mixed = store_campaign(tmp_path / "mixed", linear_campaign(3, 2, seed=6))
    store.delete_run(mixed[0], FEATURES_HASH)
    for keep in (False, True):
        res = predict(tmp_path / "mixed", tmp_path / "m.pkl", run_ids=mixed, store_predictions=keep)
        assert res.table.num_rows == 4
        assert sorted(set(res.table.column("run_id").to_pylist())) == sorted(mixed[1:])
        assert any(mixed[0] in n and "no target obstacle" in n for n in res.notes)


def test_prepare_dataset_writes_the_table_and_summarises_it_per_run(campaign_store, tmp_path: Path) -> None:
    root, ids, _f = campaign_store
    out = tmp_path / "ds.json"
    res = prepare_dataset(root, out=out, fmt="json")
    assert len(json.loads(out.read_text())) == 72
    doc = res.as_dict()
    assert (doc["n_rows"], doc["n_runs"], doc["out"], doc["skipped"]) == (72, 24, str(out), [])
    assert {"features_hash", "push_hash", "labels_view", "dropped"} <= set(doc)
    per_run = res.per_run()
    assert per_run.column_names == ["run_id", "terrain", "rock", "outcome", "f_max_n", "frames"]
    assert per_run.column("run_id").to_pylist() == sorted(ids)
    assert set(per_run.column("frames").to_pylist()) == {3}
    assert prepare_dataset(root).as_dict()["out"] is None


def test_the_fit_and_predict_results_are_plain_json_documents(campaign_store, tmp_path: Path) -> None:
    root, ids, _f = campaign_store
    fit = fit_model(root, ModelSetup(model=FitConfig(cv_folds=0)), tmp_path / "m.pkl")
    doc = json.loads(json.dumps(fit.as_dict()))
    assert (doc["model"], doc["model_id"]) == (str(tmp_path / "m.pkl"), fit.model.model_id)
    assert doc["skipped"] == []
    assert doc["split"] == "run"
    pred = json.loads(json.dumps(predict(root, tmp_path / "m.pkl", run_ids=ids[:1],
                                         store_predictions=False).as_dict(), allow_nan=False))
    assert (pred["model_id"], pred["run_ids"], pred["skipped"]) == (fit.model.model_id, ids[:1], [])
    assert len(pred["predictions"]) == 3


def test_the_collinearity_note_names_the_features_whose_signs_mean_nothing_alone() -> None:
    coefs = {"cx": {"coef": 0.5, "vif": 1.2}, "dx": {"coef": 6.4, "vif": 31.0},
             "volume_m3": {"coef": -9.2, "vif": 1e15}, "old_model": {"coef": 1.0, "vif": None}}
    note = collinearity_note(coefs)
    assert "dx 31" in note
    assert "volume_m3 inf" in note  # exactly collinear (stored as 1e15: JSON has no inf)
    assert "cx" not in note
    assert "old_model" not in note
    assert collinearity_note({"cx": {"coef": 0.5, "vif": 1.2}}) == ""


def test_configs_load_from_one_toml_file(tmp_path: Path) -> None:
    path = tmp_path / "wb.toml"
    path.write_text('[push]\nsmooth_s = 0.03\n[dataset]\nfeatures_hash = "abc"\n'
                    '[model]\nsplit = "random"\nfeatures = ["volume_m3", "theta_rad"]\n', encoding="utf-8")
    setup = load_model_configs(path, {"seed": 4, "test_size": None})
    assert setup.dataset.push.smooth_s == 0.03
    assert setup.dataset.features_hash == "abc"
    assert (setup.model.split, setup.model.seed) == ("random", 4)
    assert setup.model.features == ("volume_m3", "theta_rad")


def _cli() -> Group:
    app = Group()
    register(app)
    return app


def test_the_commands_print_json_as_documented(campaign_store, tmp_path: Path) -> None:
    root, ids, _f = campaign_store
    runner = CliRunner()
    app = _cli()
    out = runner.invoke(app, ["push-events", "--store", str(root), "--json"])
    assert out.exit_code == 0, out.output
    assert {r["run_id"] for r in json.loads(out.stdout)} == set(ids)
    csv = tmp_path / "ds.csv"
    out = runner.invoke(app, ["dataset", "--store", str(root), "--json", "--out", str(csv),
                              "--format", "csv"])
    assert out.exit_code == 0, out.output
    assert json.loads(out.output)["n_rows"] == 72
    assert len(csv.read_text().splitlines()) == 73
    model = tmp_path / "cli-model.pkl"
    out = runner.invoke(app, ["fit", "--store", str(root), "--out", str(model), "--split", "random",
                              "--test-size", "0.25", "--seed", "3", "--json"])
    assert out.exit_code == 0, out.output
    doc = json.loads(out.stdout)  # the warnings (every run held: R2 not available) are on stderr
    assert out.stderr.splitlines() == [f"warning: {w}" for w in doc["warnings"]]
    assert {"split", "n_train", "n_test", "r2", "mae", "rmse", "coverage_68", "coverage_95", "accuracy",
            "precision", "recall", "f1", "coefficients"} <= set(doc)
    assert doc["split"] == "random"
    assert doc["n_test"] == 18  # 25 % of 72 frames
    assert all({"coef", "std"} <= set(c) for c in doc["coefficients"].values())
    out = runner.invoke(app, ["predict", "--store", str(root), "--model", str(model), "--runs",
                              f"{ids[0]},{ids[1]}", "--json"])
    assert out.exit_code == 0, out.output
    pred = json.loads(out.stdout)
    assert "too few runs for the features" in out.stderr  # 24 runs for 6 features: said again at predict
    assert pred["model_id"] == doc["model_id"]
    assert len(pred["predictions"]) == 6
    assert {"f_pred_n", "f_std_n", "p_pushable", "decision", "vpp_class"} <= set(pred["predictions"][0])


def test_the_commands_print_readable_tables(campaign_store, tmp_path: Path) -> None:
    root, ids, _f = campaign_store
    runner = CliRunner()
    app = _cli()
    out = runner.invoke(app, ["dataset", "--store", str(root)])
    assert "72 rows from 24 runs" in out.output
    out = runner.invoke(app, ["fit", "--store", str(root), "--out", str(tmp_path / "m.pkl")])
    assert "run    split" in out.output
    assert "volume_m3" in out.output
    out = runner.invoke(app, ["predict", "--store", str(root), "--model", str(tmp_path / "m.pkl"),
                              "--runs", ids[0]])
    assert "(3 rows)" in out.output


@pytest.mark.slow
def test_a_simulated_campaign_goes_from_bags_to_predictions(tmp_path: Path) -> None:
    from workbench.app.config import IngestConfig
    from workbench.app.ingest import ingest
    from workbench.app.simulate import simulate
    from workbench.sim import SimConfig

    bags = simulate(6, tmp_path / "bags", "ros2-mcap", 3, SimConfig(), 2)
    results = ingest(bags, tmp_path / "store", IngestConfig())
    store = Store.open(tmp_path / "store")
    truths = []
    for bag, res in zip(bags, results, strict=True):
        truth = json.loads((bag.parent / f"{bag.name}.truth.json").read_text())
        truths.append(truth)
        # stand-in perception features until ingest computes them: the rock's true volume per frame
        frames = linear_campaign(1, 4, seed=len(truths), jitter=0.05).frame_features[0]
        frames[:, 6] = truth["volume_m3"] * (1 + 0.05 * np.arange(4))
        assert res.run_id is not None
        write_obstacles(store, res.run_id, frames)
    setup = ModelSetup(DatasetConfig(features_hash=FEATURES_HASH),
                       FitConfig(features=("volume_m3",), cv_folds=0))
    fit = fit_model(tmp_path / "store", setup, tmp_path / "sim.pkl")
    rows = {r["run_id"]: r for r in fit.dataset.table.to_pylist()}
    for res, truth in zip(results, truths, strict=True):
        row = rows[res.run_id]
        assert (row["terrain"], row["rock"]) == (truth["terrain"], truth["rock"])  # from the truth sidecar
        assert row["outcome"] == ("moved" if truth["moved"] else "not_moved")
        assert row["outcome_source"] == "truth"
    heavy = [rows[r.run_id]["f_max_n"] for r, t in zip(results, truths, strict=True) if not t["moved"]]
    assert min(heavy) > 18.0  # held at the arm's 20 N limit
    pred = predict(tmp_path / "store", tmp_path / "sim.pkl", paths=[bags[0]])
    assert [r.status for r in pred.ingest_results] == ["exists"]
    assert pred.run_ids == (results[0].run_id,)
    assert pred.table.num_rows == 4


@pytest.mark.realbags
def test_the_real_ati_recording_ingests_to_five_push_events(tmp_path: Path) -> None:
    bag = REALBAGS / "ros1-pnpush-netft" / "ft_test.bag"
    if not bag.is_file():
        pytest.skip(f"../shared/realbags not present: {bag} is needed")
    from workbench.app.config import IngestConfig
    from workbench.app.ingest import ingest

    [res] = ingest([bag], tmp_path / "store", IngestConfig())
    [push] = compute_push_events(tmp_path / "store")
    assert push.run_id == res.run_id
    assert push.n_events == 5
    assert push.f_max_n == pytest.approx(5.58, rel=0.02)
    assert push.warnings == ()
