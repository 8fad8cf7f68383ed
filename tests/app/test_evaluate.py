"""Issue #16, generalisation across campaigns: ``workbench evaluate`` scores a model on another store.

Every figure of a fit comes from the campaign it was fitted (and the pipeline tuned) on. ``evaluate``
takes a model registered in one store (``--model-store``, or a model file) and scores it on the
labelled runs of another (``--store``): every frame predicted with the model's feature and push
configs, the metrics of ``fit`` under their own names over every frame and per run, recorded in the
evaluated store's ``evaluations`` table (one row per model, the latest evaluation wins) for the
report's "Generalisation" section.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "analysis"))

from pushdata import FEATURES_HASH, linear_campaign, write_obstacles, write_push_events, write_run

from workbench.analysis import FitConfig
from workbench.app.model import ModelSetup, evaluate, fit_model
from workbench.app.report import _BUILDERS
from workbench.cli.main import main
from workbench.core import AnalysisError
from workbench.report import NO_EVALUATIONS, SECTION_TITLES, generalisation_section
from workbench.store import Store

METRICS = ("r2", "mae", "rmse", "r2_moved", "mae_moved", "rmse_moved", "n_moved", "r2_all", "r2_censored",
           "mae_censored", "rmse_censored", "n_censored", "coverage_68", "coverage_95", "accuracy", "f1")


def write_campaign(root: Path, prefix: str, n_runs: int, seed: int, *, held: int = 2,
                   features_hash: str = FEATURES_HASH) -> list[str]:
    """A store of ``n_runs`` synthetic runs (3 frames each, f_max a linear law of the features plus
    noise) whose last ``held`` runs' rocks held (their f_max a lower bound)."""
    camp = linear_campaign(n_runs, 3, seed=seed, noise_n=0.5, jitter=0.01)
    store = Store.open(root, create=True)
    ids = []
    for i in range(n_runs):
        run_id = f"{prefix}{i:03d}"
        terrain = ("uphill", "flat", "downhill")[i % 3]
        write_run(store, run_id, f"/data/{prefix}_{terrain}_rock{i % 6}_{i}.bag", wrench=None, n_frames=3)
        write_obstacles(store, run_id, camp.frame_features[i], features_hash=features_hash)
        f_max = float(camp.f_max_n[i])
        moved = i < n_runs - held
        write_push_events(store, run_id, [f_max if moved else f_max - 3.0],
                          outcome="moved" if moved else "not_moved")
        ids.append(run_id)
    return ids


def workbench(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "workbench", *args], capture_output=True, text=True,
                          check=False, timeout=120)


def in_process(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """``workbench ARGS`` run in this process (quicker than a subprocess): status, stdout, stderr."""
    with pytest.raises(SystemExit) as done:
        main(list(args))
    out = capsys.readouterr()
    return int(done.value.code or 0), out.out, out.err


@pytest.fixture(scope="module")
def stores(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, str]:
    """Campaign A (14 runs, seed 3) with a model fitted on it; campaign B (10 runs, seed 4), not."""
    base = tmp_path_factory.mktemp("evaluate")
    write_campaign(base / "a", "a", 14, seed=3)
    write_campaign(base / "b", "b", 10, seed=4)
    setup = ModelSetup(model=FitConfig(features=("volume_m3", "shape_score", "theta_rad"), cv_folds=3))
    fit = fit_model(base / "a", setup)
    return base / "a", base / "b", fit.model.model_id


def test_evaluate_scores_a_model_of_another_store_and_records_it(stores) -> None:
    a, b, model_id = stores
    res = workbench("evaluate", "--store", str(b), "--model-store", str(a), "--json")
    assert res.returncode == 0, res.stdout + res.stderr
    doc = json.loads(res.stdout)
    assert doc["model_id"] == model_id  # the latest model of --model-store
    assert Path(doc["model_store"]) == a.resolve()
    assert (doc["n_runs"], doc["n_rows"], doc["n_shared_runs"]) == (10, 30, 0)
    for key in METRICS:  # null in JSON when not a number
        assert math.isfinite(doc[key]), key
        assert math.isfinite(doc["runs"][key]), key
    assert (doc["n_moved"], doc["n_censored"]) == (24, 6)  # 2 held runs of 3 frames
    assert doc["r2_moved"] > 0.5  # the same law in both campaigns
    assert [r["run_id"] for r in doc["per_run"]] == [f"b{i:03d}" for i in range(10)]
    first = doc["per_run"][0]
    assert first["error_n"] == pytest.approx(first["f_max_n"] - first["f_pred_n"])
    assert set(doc["in_campaign"]) == {"run_split", "random_split", "cv_pooled"}

    [row] = Store.open(b, readonly=True).table("evaluations").to_pylist()
    assert row["model_id"] == model_id
    assert row["evaluated_ns"] == doc["evaluated_ns"]
    assert (row["n_runs"], row["n_rows"], row["n_moved"], row["n_censored"]) == (10, 30, 24, 6)
    assert row["r2_moved"] == pytest.approx(doc["r2_moved"])
    assert row["mae_moved_n"] == pytest.approx(doc["mae_moved"])
    assert row["run_r2_moved"] == pytest.approx(doc["runs"]["r2_moved"])
    assert json.loads(row["metrics_json"])["per_run"] == doc["per_run"]
    queried = Store.open(b, readonly=True).query("SELECT model_id, r2_censored FROM evaluations").to_pylist()
    assert queried == [{"model_id": model_id, "r2_censored": pytest.approx(doc["r2_censored"])}]


def test_the_text_shows_the_named_metrics_per_run_and_the_in_campaign_figures(stores, capsys) -> None:
    a, b, model_id = stores
    code, text, err = in_process(capsys, "evaluate", "--store", str(b), "--model",
                                 str(a / "models" / f"{model_id}.pkl"))
    assert code == 0, text + err
    assert "(10 rows)" in text  # one row per run
    assert f"model {model_id} (fitted on {a.resolve()})" in text
    assert "moved rocks (24 frames): R2" in text
    assert "per run (its frames' median prediction; 10 moved" not in text  # 8 moved, 2 held
    assert "per run (its frames' median prediction; 8 moved, 2 held): R2 moved" in text
    assert "in campaign (run split, from the model file): R2 moved" in text
    assert "evaluations table" in text


def test_a_second_evaluation_of_the_same_model_replaces_the_row(stores) -> None:
    a, b, model_id = stores
    first = evaluate(b, model_id, model_store=a)
    second = evaluate(b, model_id[:6], model_store=a)  # an id prefix, looked up in --model-store
    assert second.evaluated_ns > first.evaluated_ns
    rows = Store.open(b, readonly=True).table("evaluations").to_pylist()
    assert [(r["model_id"], r["evaluated_ns"]) for r in rows] == [(model_id, second.evaluated_ns)]


def test_an_unknown_model_id_is_a_one_line_error_with_exit_status_2(stores, capsys) -> None:
    a, b, _model_id = stores
    code, _out, err = in_process(capsys, "evaluate", "--store", str(b), "--model-store", str(a), "--model",
                                 "feedfacefeed")
    assert code == 2, err
    assert "Traceback" not in err
    [line] = err.strip().splitlines()
    assert "feedfacefeed" in line
    assert "workbench models" in line


def test_a_store_without_models_and_no_model_named_says_how(stores, capsys) -> None:
    _a, b, _model_id = stores
    code, _out, err = in_process(capsys, "evaluate", "--store", str(b))
    assert code == 1
    [line] = err.strip().splitlines()
    assert "--model-store" in line


def test_features_under_another_config_that_cannot_be_computed_fail_saying_how(stores, tmp_path) -> None:
    a, _b, model_id = stores
    write_campaign(tmp_path / "c", "c", 4, seed=5, features_hash="0123abcd0123abcd")
    with pytest.raises(AnalysisError, match="workbench features") as err:
        evaluate(tmp_path / "c", model_id, model_store=a)
    assert "\n" not in str(err.value)
    assert "0123abcd0123abcd" in str(err.value)


def test_the_report_carries_the_evaluation_in_its_generalisation_section(stores) -> None:
    a, b, model_id = stores
    assert "generalisation" in SECTION_TITLES
    assert "generalisation" in _BUILDERS
    evaluate(b, model_id, model_store=a)
    section = generalisation_section(Store.open(b, readonly=True).table("evaluations").to_pylist())
    assert section.missing is None
    [ev] = section.table("evaluations").records()
    assert (ev["model_id"], ev["n_runs"], ev["fitted_on"]) == (model_id, 10, str(a.resolve()))
    rows = section.table("comparison").records()
    assert [r["figures"] for r in rows] == ["in campaign: run split (test side)",
                                            "in campaign: pooled out-of-fold CV", "this store (evaluate)"]
    here = rows[-1]["r2_moved"]
    assert isinstance(here, float)
    assert rows[0]["r2_moved_gap"] == pytest.approx(here - float(rows[0]["r2_moved"]))
    assert np.isfinite(here)
    empty = generalisation_section([])
    assert empty.missing == NO_EVALUATIONS
    assert "workbench evaluate" in empty.missing
