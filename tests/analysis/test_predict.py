"""Predictions: f_max with its spread, P(pushable) from the predictive normal, and the decision,
which VPP class S (not pushable without interaction) and O (override) take over from the model."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest
from scipy.stats import norm

from workbench.analysis import FEATURE_COLUMNS, FitConfig, PushabilityModel, fit_estimator, predict_frames

FEATURES = ("volume_m3",)


def _model() -> PushabilityModel:
    rng = np.random.default_rng(0)
    v = rng.uniform(0.0, 0.04, 500)
    f = 1000.0 * v + rng.normal(scale=1.0, size=500)  # 20 N at 0.02 m^3
    pipe = fit_estimator(FitConfig(features=FEATURES), v[:, None], f)
    return PushabilityModel(pipe, "bayesian_ridge", FEATURES, "f_max_n", 20.0, 0.5, "fh", "ph", {}, "c", (),
                            {}, {}, model_id="m1")


def _frames(volumes: list[float], classes: list[str | None]) -> pa.Table:
    n = len(volumes)
    cols: dict[str, object] = {"run_id": ["r"] * n, "topic": ["/c"] * n, "frame_index": list(range(n)),
                               "stamp_ns": list(range(n)), "obstacle": [0] * n, "vpp_class": classes}
    cols.update({c: [0.0] * n for c in FEATURE_COLUMNS})
    cols["volume_m3"] = volumes
    return pa.table(cols)


def test_predictions_carry_mean_spread_probability_and_decision() -> None:
    model = _model()
    out = predict_frames(model, _frames([0.005, 0.02, 0.035], ["P", "P", "P"])).to_pylist()
    assert [r["f_pred_n"] for r in out] == pytest.approx([5.0, 20.0, 35.0], abs=0.5)
    for r in out:
        assert r["f_std_n"] == pytest.approx(1.0, rel=0.1)
        assert r["p_pushable"] == pytest.approx(norm.cdf((20.0 - r["f_pred_n"]) / r["f_std_n"]))
        assert r["model_id"] == "m1"
        assert r["delta_n"] == 20.0
    assert [r["decision"] for r in out] == ["pushable", "not_pushable" if out[1]["p_pushable"] < 0.5
                                            else "pushable", "not_pushable"]
    assert {r["decision_source"] for r in out} == {"model"}


def test_vpp_class_s_is_not_pushable_without_interaction_and_o_is_an_override() -> None:
    out = predict_frames(_model(), _frames([0.001, 0.001, 0.001], ["S", "O", "P"])).to_pylist()
    assert [(r["decision"], r["decision_source"]) for r in out] == [
        ("not_pushable", "vpp_static"), ("override", "vpp_override"), ("pushable", "model")]
    assert all(r["p_pushable"] > 0.99 for r in out)  # the model's view is still reported


def test_a_frame_with_a_missing_feature_is_undecided_unless_its_class_decides() -> None:
    out = predict_frames(_model(), _frames([float("nan"), float("nan")], ["P", "S"])).to_pylist()
    assert (out[0]["decision"], out[0]["decision_source"]) == ("unknown", "missing_features")
    assert np.isnan(out[0]["f_pred_n"])
    assert out[1]["decision"] == "not_pushable"


def test_delta_and_the_probability_needed_can_be_changed_per_call() -> None:
    frames = _frames([0.018], ["P"])  # about 18 +- 1 N: P(pushable) about 0.98
    assert predict_frames(_model(), frames).column("decision").to_pylist() == ["pushable"]
    assert predict_frames(_model(), frames, delta_n=10.0).column("decision").to_pylist() == ["not_pushable"]
    assert predict_frames(_model(), frames, p_min=0.999).column("decision").to_pylist() == ["not_pushable"]
