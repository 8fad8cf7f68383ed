"""Model files keep the pipeline with its provenance, load back to the same predictions, and refuse
files of another feature version or format with a clear error."""

from __future__ import annotations

import json
import pickle
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from pushdata import linear_campaign

from workbench.analysis import (
    DEFAULT_FEATURES,
    FEATURE_COLUMNS,
    FEATURE_VERSION,
    FitConfig,
    PushabilityModel,
    check_features,
    fit_estimator,
    load_model,
    save_model,
)
from workbench.core.errors import AnalysisError


def _model() -> tuple[PushabilityModel, np.ndarray]:
    camp = linear_campaign(200, 1, seed=9)
    cols = [FEATURE_COLUMNS.index(f) for f in DEFAULT_FEATURES]
    x = camp.frame_features[:, 0, cols]
    pipeline = fit_estimator(FitConfig(), x, camp.f_max_n)
    model = PushabilityModel(
        pipeline=pipeline, estimator="bayesian_ridge", features=DEFAULT_FEATURES, target="f_max_n",
        delta_n=20.0, p_min=0.5, features_hash="f0f0f0f0f0f0f0f0", push_hash="0123456789abcdef",
        config={"model": {"split": "run"}}, config_hash="cafecafecafecafe", run_ids=("a", "b"),
        versions={"scikit-learn": "1.9.1"}, metrics={"r2": 0.9})
    return model, x


def test_a_saved_model_loads_back_with_its_provenance_and_the_same_predictions(tmp_path: Path) -> None:
    model, x = _model()
    saved = save_model(model, tmp_path / "m.pkl")
    loaded = load_model(tmp_path / "m.pkl")
    assert loaded.model_id == saved.model_id != ""
    assert loaded.features == DEFAULT_FEATURES
    assert (loaded.features_hash, loaded.push_hash, loaded.config_hash) == \
        ("f0f0f0f0f0f0f0f0", "0123456789abcdef", "cafecafecafecafe")
    assert loaded.run_ids == ("a", "b")
    assert loaded.metrics == {"r2": 0.9}
    assert loaded.feature_version == FEATURE_VERSION
    mean0, std0 = model.predict(x)
    mean1, std1 = loaded.predict(x)
    assert np.array_equal(mean0, mean1)
    assert np.array_equal(std0, std1)
    meta = json.loads((tmp_path / "m.pkl.json").read_text())
    assert meta["model_id"] == saved.model_id
    assert meta["features"] == list(DEFAULT_FEATURES)
    assert len(meta["scaler"]["mean"]) == len(DEFAULT_FEATURES)


def _rewrite(path: Path, **changes: object) -> None:
    doc = pickle.loads(path.read_bytes())
    for key, value in changes.items():
        if key in doc:
            doc[key] = value
        else:
            doc["meta"][key] = value
    path.write_bytes(pickle.dumps(doc))


def test_a_model_of_another_feature_version_is_refused_with_what_to_do(tmp_path: Path) -> None:
    model, _x = _model()
    save_model(model, tmp_path / "m.pkl")
    _rewrite(tmp_path / "m.pkl", feature_version="obstacles.v0+dataset.v0")
    with pytest.raises(AnalysisError, match=r"feature version 'obstacles.v0\+dataset.v0'.*refit"):
        load_model(tmp_path / "m.pkl")


def test_other_files_are_not_mistaken_for_models(tmp_path: Path) -> None:
    with pytest.raises(AnalysisError, match="no model file"):
        load_model(tmp_path / "missing.pkl")
    (tmp_path / "text.pkl").write_text("hello")
    with pytest.raises(AnalysisError, match="not a workbench model file"):
        load_model(tmp_path / "text.pkl")
    (tmp_path / "dict.pkl").write_bytes(pickle.dumps({"format": "something else"}))
    with pytest.raises(AnalysisError, match="not a workbench model file"):
        load_model(tmp_path / "dict.pkl")
    model, _x = _model()
    save_model(model, tmp_path / "old.pkl")
    _rewrite(tmp_path / "old.pkl", format_version=99)
    with pytest.raises(AnalysisError, match="format version 99"):
        load_model(tmp_path / "old.pkl")


def test_features_of_another_feature_config_are_refused() -> None:
    model, x = _model()
    check_features(model, "f0f0f0f0f0f0f0f0")
    with pytest.raises(AnalysisError, match="trained on config 'f0f0f0f0f0f0f0f0'"):
        check_features(model, "1111111111111111", ["run-x"])
    with pytest.raises(AnalysisError, match=f"takes {len(DEFAULT_FEATURES)} features"):
        model.predict(x[:, :3])
    assert replace(model, model_id="x").model_id == "x"
