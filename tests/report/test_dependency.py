"""The dependency section: each feature's effect on the predicted force with its band, and the
prediction frame by frame along the approach of a moved and a held rock per terrain."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pyarrow as pa
import pytest

from workbench.analysis import DEFAULT_FEATURES, FitConfig, PushabilityModel, coefficients, fit_estimator
from workbench.analysis.matrix import feature_matrix, matrices
from workbench.report import NO_MODEL, DependencyInputs, dependency_section, section_figures
from workbench.report.dependency import EFFECT_POINTS, choose_approach_runs

FRAMES = 8
DELTA_N = 20.0


def linear_frames(n_runs: int = 40, seed: int = 0) -> pa.Table:
    """Frames whose run's force is f = 10 + 5 * volume (no other feature matters): volume a run's
    constant (0 to 4, made up units) with a little perception noise per frame, the others noise;
    rocks needing more than the limit hold at it (outcome not_moved, f_max the limit: a lower bound)."""
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(n_runs):
        volume = rng.uniform(0.0, 4.0)
        need = 10.0 + 5.0 * volume + rng.normal(0.0, 0.2)
        held = need > DELTA_N
        rows += [{
            "run_id": f"run{k:02d}", "topic": "/camera/points", "frame_index": j,
            "stamp_ns": 1_000_000_000 * k + 250_000_000 * j, "cx": 2.5 - 0.2 * j + rng.normal(0.0, 0.05),
            "cy": rng.normal(0.0, 0.1), "cz": rng.normal(0.1, 0.05),
            "volume_m3": volume + rng.normal(0.0, 0.01), "shape_score": rng.uniform(0.05, 0.2),
            "theta_rad": rng.normal(1.57, 0.1), "terrain": ("flat", "uphill")[k % 2], "rock": f"rock{k % 5}",
            "outcome": "not_moved" if held else "moved", "f_max_n": DELTA_N if held else need,
        } for j in range(FRAMES)]
    return pa.Table.from_pylist(rows)


def fitted(frames: pa.Table, estimator: str = "censored_bayes") -> PushabilityModel:
    cfg = FitConfig(estimator=estimator, features=DEFAULT_FEATURES)
    data = matrices(frames, cfg.features, "f_max_n")
    pipeline = fit_estimator(cfg, data.x, data.y, data.censored, data.groups)
    coefs, intercept = coefficients(pipeline, cfg.features)
    runs = tuple(sorted(set(frames.column("run_id").to_pylist())))
    return PushabilityModel(
        pipeline=pipeline, estimator=estimator, features=cfg.features, target="f_max_n", delta_n=DELTA_N,
        p_min=0.5, features_hash="feedfacefeedface", push_hash="0123456789abcdef", config={}, config_hash="",
        run_ids=runs, versions={}, model_id="0" * 16,
        metrics={"n_runs": len(runs), "n_rows": frames.num_rows, "intercept_n": intercept,
                 "coefficients": {k: c.as_dict() for k, c in coefs.items()}},
    )


@pytest.fixture(scope="module")
def frames() -> pa.Table:
    return linear_frames()


@pytest.fixture(scope="module")
def linear(frames):
    model = fitted(frames)
    runs = tuple(sorted(set(frames.column("run_id").to_pylist())))
    return model, dependency_section(model, inputs=DependencyInputs(frames, runs), delta_n=DELTA_N)


def curve(section, feature: str) -> tuple[np.ndarray, np.ndarray]:
    rows = [r for r in section.table("effects").records() if r["feature"] == feature]
    values = np.array([r["value"] for r in rows], dtype=float)
    return values, np.array([r["f_pred_n"] for r in rows], dtype=float)


def test_the_effect_of_volume_has_the_slope_of_the_truth_and_the_other_features_are_flat(linear):
    _, section = linear
    v, f = curve(section, "volume_m3")
    assert v.size == EFFECT_POINTS
    assert np.polyfit(v, f, 1)[0] == pytest.approx(5.0, abs=0.25)
    ref = {r["feature"]: r for r in section.table("effect_reference").records()}
    assert ref["volume_m3"]["slope_n_per_unit"] == pytest.approx(5.0, abs=0.25)
    for name in DEFAULT_FEATURES:
        if name != "volume_m3":
            _, g = curve(section, name)
            assert abs(g[-1] - g[0]) < 0.5, name  # against +5 N per unit of volume over a range of ~4 units


def test_each_feature_sweeps_its_5th_to_95th_percentile_with_the_others_at_their_medians(linear, frames):
    model, section = linear
    x = feature_matrix(frames, model.features)
    lo, med, hi = np.percentile(x, [5, 50, 95], axis=0)
    for j, name in enumerate(model.features):
        v, f = curve(section, name)
        assert (v[0], v[-1]) == pytest.approx((lo[j], hi[j]))
        at = np.tile(med, (1, 1))
        at[0, j] = v[0]
        assert f[0] == pytest.approx(model.predict(at)[0][0])
    rows = section.table("effects").records()
    assert all(r["lo95_n"] < r["f_pred_n"] < r["hi95_n"] for r in rows)
    assert section.table("effect_runs").n_rows == len(model.run_ids) * len(model.features)


def test_the_approach_has_one_row_per_frame_of_a_moved_and_a_held_run_per_terrain(linear, frames):
    _, section = linear
    rows = section.table("approach").records()
    per_run = Counter(r["run_id"] for r in rows)
    assert set(per_run.values()) == {FRAMES}
    kinds = {(r["terrain"], r["held"]) for r in rows}
    assert kinds == {("flat", False), ("flat", True), ("uphill", False), ("uphill", True)}
    assert len(per_run) == 4
    for run in per_run:
        t = [r["t_s"] for r in rows if r["run_id"] == run]
        assert t[0] == 0.0
        assert t == sorted(t)
        assert np.diff(t) == pytest.approx(0.25)
    assert all(r["lo95_n"] < r["f_pred_n"] < r["hi95_n"] for r in rows)
    names = {f.name for f in section_figures(section)}
    assert names == {"coefficients", "feature_effects", "prediction_along_approach"}


def test_the_runs_drawn_are_the_median_moved_and_held_run_of_each_terrain():
    runs = [
        {"run_id": "a", "terrain": "flat", "outcome": "moved", "f_max_n": 3.0},
        {"run_id": "b", "terrain": "flat", "outcome": "moved", "f_max_n": 5.0},
        {"run_id": "c", "terrain": "flat", "outcome": "moved", "f_max_n": 9.0},
        {"run_id": "d", "terrain": "flat", "outcome": "not_moved", "f_max_n": 21.0},
        {"run_id": "e", "terrain": None, "outcome": "unknown", "f_max_n": 4.0},
        {"run_id": "f", "terrain": "downhill", "outcome": "not_moved", "f_max_n": 22.0},
    ]
    assert choose_approach_runs(runs) == ["f", "b", "d", "e"]  # downhill, flat, then unlabelled last
    assert choose_approach_runs(runs, max_terrains=1) == ["f"]


def test_without_a_model_the_section_says_how_to_fit_one():
    section = dependency_section(None)
    assert section.missing == NO_MODEL
    assert section_figures(section) == []


def test_a_gaussian_process_has_effects_and_an_approach_but_no_coefficients(frames):
    model = fitted(frames, "gaussian_process")
    assert not model.metrics["coefficients"]
    runs = tuple(sorted(set(frames.column("run_id").to_pylist())))
    section = dependency_section(model, inputs=DependencyInputs(frames, runs), delta_n=DELTA_N)
    assert section.missing is None
    assert "no linear coefficients" in section.caption
    assert {t.name for t in section.tables} == {"effects", "effect_reference", "effect_runs", "approach"}
    assert {f.name for f in section_figures(section)} == {"feature_effects", "prediction_along_approach"}
    without = dependency_section(model, inputs_problem="the dataset could not be rebuilt")
    assert without.missing is not None
    assert "no linear coefficients" in without.missing


def test_a_linear_model_without_its_dataset_still_shows_its_coefficients(linear):
    model, _ = linear
    section = dependency_section(model, inputs_problem="the model's push config does not reproduce it")
    assert section.missing is None
    assert [t.name for t in section.tables] == ["coefficients"]
    assert any("push config" in n for n in section.notes)
    assert [f.name for f in section_figures(section)] == ["coefficients"]


def test_the_known_report_draws_the_approach_of_its_runs_frame_by_frame(known_report):
    from knownstore import FRAMES_PER_RUN

    section = known_report.context.section("dependency")
    assert section.missing is None
    rows = section.table("approach").records()
    assert rows
    assert set(Counter(r["run_id"] for r in rows).values()) == {FRAMES_PER_RUN}
    assert (known_report.files.out_dir / "data" / "dependency__approach.csv").exists()
