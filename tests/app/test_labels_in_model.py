"""Labels entered by a person change the dataset and the fit; the simulator's campaign shows the study's
dependencies once labelled."""

from __future__ import annotations

from pathlib import Path

import pytest

from workbench.app.config import IngestConfig
from workbench.app.ingest import ingest
from workbench.app.label import SetRequest, set_labels
from workbench.app.model import ModelSetup, fit_model, make_dataset
from workbench.app.perception import PerceptionConfig
from workbench.app.simulate import simulate, write_truth_labels
from workbench.features import PushConfig
from workbench.sim import SimConfig


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("labelled")
    bags = simulate(36, out / "bags", "ros2-mcap", 1, SimConfig(), 2)
    results = ingest(bags, out / "store", IngestConfig(), jobs=2, perception=PerceptionConfig(),
                     push=PushConfig())
    from workbench.app.label import import_labels

    write_truth_labels(results, out / "truth.csv")
    import_labels(out / "store", out / "truth.csv", author="test")
    return out / "store"


@pytest.mark.slow
def test_a_run_labelled_invalid_drops_out_of_the_dataset_and_the_fit(store: Path, tmp_path: Path) -> None:
    before = make_dataset(store)
    victim = before.run_ids[0]
    fit_before = fit_model(store, ModelSetup(), tmp_path / "a.pkl")
    set_labels(store, SetRequest(run=victim, valid=False), author="test")
    after = make_dataset(store)
    assert victim not in after.run_ids
    assert victim in after.dropped["invalid"]
    assert len(after.run_ids) == len(before.run_ids) - 1
    fit_after = fit_model(store, ModelSetup(), tmp_path / "b.pkl")
    assert fit_after.evaluation.n_runs == fit_before.evaluation.n_runs - 1
    set_labels(store, SetRequest(run=victim, valid=True), author="test")
    assert victim in make_dataset(store).run_ids


@pytest.mark.slow
def test_on_a_simulated_campaign_volume_and_slope_push_the_force_up_more_than_position(
        store: Path, tmp_path: Path) -> None:
    # the default model: held rocks as lower bounds, rock size entered once (as volume)
    coefs = fit_model(store, ModelSetup(), tmp_path / "m.pkl").evaluation.as_dict()["coefficients"]
    # slope signed along the approach (uphill positive) is theta - pi/2 (slope_rad is the unsigned tilt)
    volume, slope = coefs["volume_m3"]["coef"], coefs["theta_rad"]["coef"]
    position = max(abs(coefs[c]["coef"]) for c in ("cx", "cy"))
    assert volume > 0
    assert slope > 0
    assert min(volume, slope) > position


@pytest.mark.slow
def test_reading_held_rocks_as_exact_forces_hides_the_volume_effect(store: Path, tmp_path: Path) -> None:
    """Why the default is censored: the study's model as published (every peak an exact target)
    sees the heavy rocks all at the 20 N limit and draws a far weaker volume effect; its
    pushable decisions on held-out runs are worse."""
    from workbench.analysis import FitConfig

    censored = fit_model(store, ModelSetup(), tmp_path / "c.pkl").evaluation.as_dict()
    exact = fit_model(store, ModelSetup(model=FitConfig(estimator="bayesian_ridge")),
                      tmp_path / "e.pkl").evaluation.as_dict()
    assert exact["coefficients"]["volume_m3"]["coef"] < 0.5 * censored["coefficients"]["volume_m3"]["coef"]
    assert censored["cv"]["mean"]["accuracy"] > exact["cv"]["mean"]["accuracy"]
