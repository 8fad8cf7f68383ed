"""The claims section: every claim of the study a row with its number, its interval and a verdict, for
the default model and the study's model, on small campaigns with a known law."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pyarrow as pa
import pytest

from workbench.analysis import FitConfig, WarningLog, fit_estimator, matrices
from workbench.report import STUDY_FEATURES, ClaimsInputs, QualityInputs, claims_section, section_figures
from workbench.report.claims import CLAIM_COLUMNS, _fit_model, _run_bootstrap, study_fit_config

TRUE_M3 = {"r0": 0.012, "r1": 0.005, "r2": 0.0025, "r3": 0.001}
SLOPE_DEG = {"downhill": 84.0, "flat": 90.0, "uphill": 97.0}
DELTA_N = 20.0


def campaign(*, position_n_per_m: float = 0.0, flat_deg: float = 90.0, swap: bool = False, n_runs: int = 36,
             frames: int = 6, seed: int = 0) -> ClaimsInputs:
    """A campaign with a known law: the force a rock needs grows with its volume and the slope (and
    with cx by ``position_n_per_m``); a rock needing more than 20 N holds, its f_max a little above
    20 N. ``flat_deg``: what θ reads on flat ground; ``swap``: perception swaps the sizes of r1, r2."""
    rng = np.random.default_rng(seed)
    cols: dict[str, list[Any]] = {k: [] for k in ("run_id", *STUDY_FEATURES, "f_max_n", "outcome")}
    theta_rows, volume_rows, runs = [], [], []
    for i in range(n_runs):
        run = f"run{i:02d}"
        terrain = ("downhill", "flat", "uphill")[i % 3]
        rock = tuple(TRUE_M3)[(i // 3) % 4]
        seen_as = {"r1": "r2", "r2": "r1"}.get(rock, rock) if swap else rock
        theta_deg = (flat_deg if terrain == "flat" else SLOPE_DEG[terrain]) + rng.normal(0.0, 0.3)
        cx, cy, cz = rng.uniform(1.0, 3.0), rng.uniform(-0.5, 0.5), rng.normal(0.0, 0.05)
        need = (2.0 + 2500.0 * TRUE_M3[rock] + 0.4 * (theta_deg - 90.0) + position_n_per_m * cx
                + rng.normal(0, 1))
        moved = need <= DELTA_N
        f_max = need if moved else DELTA_N + abs(rng.normal(0.8, 0.4))
        runs.append({"run_id": run, "valid": True, "f_max_n": f_max,
                     "outcome": "moved" if moved else "not_moved", "outcome_source": "truth"})
        for _ in range(frames):
            v = TRUE_M3[seen_as] * 1.3 * rng.lognormal(0.0, 0.05)
            side = v ** (1 / 3)
            theta = math.radians(theta_deg + rng.normal(0.0, 0.4))
            row = {"run_id": run, "cx": cx + rng.normal(0, 0.01), "cy": cy + rng.normal(0, 0.01),
                   "cz": cz + rng.normal(0, 0.005), "dx": side * rng.lognormal(0, 0.05),
                   "dy": side * rng.lognormal(0, 0.05), "dz": side * rng.lognormal(0, 0.05), "volume_m3": v,
                   "shape_score": rng.uniform(0.1, 0.3), "theta_rad": theta, "f_max_n": f_max,
                   "outcome": "moved" if moved else "not_moved"}
            for k, val in row.items():
                cols[k].append(val)
            theta_rows.append({"run_id": run, "value": theta, "grp": terrain})
            volume_rows.append({"run_id": run, "value": v, "grp": rock})
    table = pa.table(cols)
    model = QualityInputs(FitConfig(), table, n_runs)
    return ClaimsInputs(theta_rows, volume_rows, dict(TRUE_M3), runs, model)


@pytest.fixture(scope="module")
def null() -> Any:
    """The claims of a campaign where position does not matter."""
    return claims_section(campaign(), delta_n=DELTA_N)


def claims(section: Any) -> dict[str, dict[str, Any]]:
    return {r["claim"]: r for r in section.table("claims").records()}


def test_every_claim_has_a_number_an_interval_and_a_verdict_for_both_models(null):
    rows = null.table("claims").records()
    assert len(rows) == 11
    assert tuple(null.table("claims").columns) == CLAIM_COLUMNS
    for r in rows:
        for side in ("default", "study"):
            value, lo, hi, ok = (r[f"{side}_{k}"] for k in ("value", "lo95", "hi95", "pass"))
            assert all(isinstance(v, float) and math.isfinite(v) for v in (value, lo, hi)), (r["claim"], side)
            assert lo <= hi
            assert isinstance(ok, bool), (r["claim"], side)
        assert isinstance(r["study_runs_pass"], bool)
    assert {r["source"] for r in rows} == {"perception", "outcomes", "model"}
    assert len(null.notes) >= 11  # one verdict line per claim
    assert "too narrow by up to sqrt(frames per run)" in null.caption


def test_the_known_law_passes_every_claim_with_the_default_model(null):
    verdicts = {name: r["default_pass"] for name, r in claims(null).items()}
    assert all(verdicts.values()), verdicts
    assert null.facts["n_default_pass"] == 11


def test_a_position_that_changes_the_force_fails_the_position_claim_for_both_models():
    section = claims_section(campaign(position_n_per_m=4.0), delta_n=DELTA_N)
    cx = claims(section)["position does not matter: cx"]
    assert cx["default_pass"] is False
    assert cx["default_lo95"] > 0
    assert cx["study_pass"] is False
    assert cx["study_runs_pass"] is False
    assert claims(section)["position does not matter: cz"]["default_pass"] is True


def test_theta_on_flat_ground_off_90_degrees_fails_and_the_order_claim_follows_the_medians():
    rows = claims(claims_section(campaign(flat_deg=94.0, n_runs=18), delta_n=DELTA_N, n_boot=50))
    flat = rows["θ is 90° on flat ground"]
    assert flat["default_value"] == pytest.approx(94.0, abs=0.5)
    assert flat["default_pass"] is False
    assert rows["θ orders the terrains: downhill < flat < uphill"]["default_pass"] is True
    rows = claims(claims_section(campaign(flat_deg=98.5, n_runs=18), delta_n=DELTA_N, n_boot=50))
    assert rows["θ orders the terrains: downhill < flat < uphill"]["default_pass"] is False


def test_the_theta_intervals_are_over_runs():
    section = claims_section(campaign(n_runs=18), delta_n=DELTA_N, n_boot=50)
    summary = {r["terrain"]: r for r in section.table("theta_by_terrain").records()}
    assert summary["flat"]["n_runs"] == 6
    assert summary["flat"]["lo95_deg"] < summary["flat"]["median_deg"] < summary["flat"]["hi95_deg"]


def test_the_volume_order_fails_when_perception_swaps_two_rocks(null):
    assert claims(null)["perceived volume ranks the rocks as their true volumes do"]["default_value"] == 1.0
    row = claims(claims_section(campaign(swap=True, n_runs=24), delta_n=DELTA_N, n_boot=50))[
        "perceived volume ranks the rocks as their true volumes do"]
    assert row["default_value"] == pytest.approx(0.8)  # one swap of neighbours among four rocks
    assert row["default_pass"] is False


def test_the_limit_claim_finds_where_moved_and_held_runs_separate(null):
    row = claims(null)["rocks stop moving at the arm's limit δ = 20 N"]
    assert row["default_lo95"] <= 20.0 <= row["default_hi95"]
    assert row["default_pass"] is True
    fit = null.table("limit_fit").records()[0]
    assert fit["max_moved_n"] < 20.0 < fit["min_held_n"]  # separated: the interval spans the gap
    assert row["default_lo95"] <= fit["max_moved_n"]
    assert row["default_hi95"] >= fit["min_held_n"]
    assert row["default_value"] == pytest.approx((fit["max_moved_n"] + fit["min_held_n"]) / 2, abs=0.05)
    other = claims(claims_section(campaign(), delta_n=12.0, n_boot=50))
    assert other["rocks stop moving at the arm's limit δ = 12 N"]["default_pass"] is False  # data: 20 N


def test_the_limit_interval_is_finite_where_moved_and_held_runs_overlap():
    runs = [{"run_id": f"m{i}", "f_max_n": f, "outcome": "moved"}
            for i, f in enumerate(np.linspace(2, 21, 40))]
    runs += [{"run_id": f"h{i}", "f_max_n": f, "outcome": "not_moved"}
             for i, f in enumerate(np.linspace(18, 30, 20))]
    row = claims(claims_section(ClaimsInputs(runs=runs), delta_n=DELTA_N, n_boot=10))[
        "rocks stop moving at the arm's limit δ = 20 N"]
    assert 17.0 < row["default_lo95"] < row["default_value"] < row["default_hi95"] < 22.0
    assert row["default_hi95"] - row["default_lo95"] < 4.0


def test_the_study_model_intervals_are_narrower_than_its_run_level_ones(null):
    rows = [r for r in null.table("claims").records() if r["source"] == "model"]
    for r in rows:
        assert r["study_hi95"] - r["study_lo95"] < r["study_runs_hi95"] - r["study_runs_lo95"], r["claim"]
    coefs = null.table("coefficients").records()
    assert {(r["model"], r["interval"]) for r in coefs} == {
        ("default", "run-level"), ("study", "frames independent"), ("study", "run bootstrap")}
    assert {r["feature"] for r in coefs if r["model"] == "study"} == set(STUDY_FEATURES)


def test_a_run_bootstrap_replicate_is_the_study_models_fit_on_the_drawn_runs():
    inputs = campaign(n_runs=12).model
    assert inputs is not None
    config = study_fit_config(inputs.fit)
    fit = _fit_model(config, inputs, WarningLog(), "study")
    data = matrices(inputs.table, config.features, config.target)
    pick = np.array([0, 0, 3, 5, 5, 5, 7, 8, 9, 9, 10, 11])

    class Fixed:
        def integers(self, lo: int, hi: int, n: int) -> np.ndarray:
            return pick

    name = "volume_m3"
    lo, hi = _run_bootstrap(fit, inputs, Fixed(), 1)[name]
    rows = np.concatenate([np.flatnonzero(data.groups == g) for g in pick])
    refit = fit_estimator(config, data.x[rows], data.y[rows])
    j = config.features.index(name)
    model = refit.named_steps["model"]
    expected = model.coef_[j] / refit.named_steps["scaler"].scale_[j] * data.x[:, j].std()
    assert lo == hi == pytest.approx(expected, rel=1e-6)


def test_without_a_dataset_the_model_claims_say_why_and_the_perception_claims_stand():
    full = campaign(n_runs=12)
    inputs = ClaimsInputs(full.theta, full.volume, full.true_volumes, full.runs, None, "no push events")
    rows = claims(claims_section(inputs, delta_n=DELTA_N, n_boot=20))
    volume = rows["the force grows with volume"]
    assert volume["default_value"] is None
    assert volume["default_pass"] is None
    assert "no push events" in volume["statistic"]
    assert rows["θ is 90° on flat ground"]["default_pass"] is True
    empty = claims_section(ClaimsInputs(model_problem="no labels"), delta_n=DELTA_N)
    assert empty.missing == "no labels"


def test_the_claims_figure_draws_four_panels(null):
    [fig] = section_figures(null)
    assert fig.name == "claims"
    assert len(fig.figure.get_axes()) == 4
