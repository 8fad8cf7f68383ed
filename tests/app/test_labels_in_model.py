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
    bags = simulate(18, out / "bags", "ros2-mcap", 1, SimConfig(), 2)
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
@pytest.mark.xfail(reason="issue 6 open: a linear model of f_max, which saturates at the 20 N arm limit, "
                          "splits rock size between volume and every other size proxy (box dimensions, "
                          "and the approach distance, since the far side of a rock is hidden from afar): "
                          "this 18-run campaign gives volume -13.3, dz +9.1, theta -0.2, cx +1.0 N per std",
                   strict=False)
def test_on_a_simulated_campaign_volume_and_slope_push_the_force_up_more_than_position(
        store: Path, tmp_path: Path) -> None:
    coefs = fit_model(store, ModelSetup(), tmp_path / "m.pkl").evaluation.as_dict()["coefficients"]
    # slope signed along the approach (uphill positive): theta - pi/2 (slope_rad is the unsigned tilt)
    volume, slope = coefs["volume_m3"]["coef"], coefs["theta_rad"]["coef"]
    position = max(abs(coefs[c]["coef"]) for c in ("cx", "cy") if c in coefs)
    assert volume > 0
    assert slope > 0
    assert min(volume, slope) > position
