"""Issue #15 item 3: ``workbench predict new-bags/`` scores bags it ingests itself.

Before, predict ingested new bags without features and then said ``no target obstacle in any frame
...; nothing to score`` with ``"predictions": []``; it worked only after a separate ``workbench
features``. Now the bags are ingested with the features (under the feature config the model records)
and the push events, as ``workbench ingest`` does, and a run that lacks those features gets them.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from workbench.analysis import FitConfig
from workbench.app.intake import ingest_inputs, load_ingest_setup
from workbench.app.model import ModelSetup, fit_model, predict
from workbench.app.simulate import simulate
from workbench.sim import SimConfig
from workbench.store import Store


@pytest.fixture(scope="module")
def fitted(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, str]:
    """Three simulated runs: two ingested (with features) and fitted on, one bag left new."""
    base = tmp_path_factory.mktemp("predict_new")
    bags = simulate(3, base / "bags", "ros2-mcap", 0, SimConfig(), 2)
    new = base / "new"
    new.mkdir()
    shutil.move(bags[-1], new / bags[-1].name)
    shutil.move(bags[-1].parent / f"{bags[-1].name}.truth.json", new)
    batch = ingest_inputs(bags[:-1], base / "store", load_ingest_setup(None))
    assert batch.n_stored == 2
    setup = ModelSetup(model=FitConfig(cv_folds=0, features=("volume_m3", "theta_rad")))
    fit = fit_model(base / "store", setup)
    return base / "store", new, fit.model.model_id


def test_predict_on_new_bags_ingests_their_features_and_scores_every_frame(fitted) -> None:
    root, new, model_id = fitted
    res = subprocess.run([sys.executable, "-m", "workbench", "predict", str(new), "--store", str(root),
                          "--json"], capture_output=True, text=True, check=False, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "no target obstacle" not in res.stderr
    doc = json.loads(res.stdout)
    assert doc["model_id"] == model_id  # the store's latest model, no --model needed
    [run_id] = doc["run_ids"]
    rows = doc["predictions"]
    assert rows, "no predictions"
    assert {r["run_id"] for r in rows} == {run_id}
    for r in rows:
        assert math.isfinite(r["f_pred_n"])
        assert math.isfinite(r["f_std_n"])
        assert r["f_std_n"] > 0
        assert 0.0 <= r["p_pushable"] <= 1.0
    store = Store.open(root, readonly=True)
    [name] = store.query(f"SELECT name FROM run_names WHERE run_id = '{run_id}'").column("name").to_pylist()
    assert name == next(p.name for p in new.iterdir() if p.is_dir())
    n_frames = store.query(f"SELECT n_frames FROM runs WHERE run_id = '{run_id}'").column(0).to_pylist()
    assert len(rows) == n_frames[0]  # the rock is the target in every frame of a simulated push


def test_a_run_without_the_models_features_gets_them_computed(fitted) -> None:
    root, _new, model_id = fitted
    store = Store.open(root)
    model_key = store.query("SELECT features_hash FROM models").column(0).to_pylist()[0]
    run_id = store.run_ids(model_key)[0]
    store.delete_run(run_id, model_key)  # as if ingested with --no-features
    res = predict(root, run_ids=[run_id], store_predictions=False)
    assert res.model.model_id == model_id
    assert res.skipped == ()
    assert res.table.num_rows > 0
    assert store.has_run(run_id, scope_key=model_key)
