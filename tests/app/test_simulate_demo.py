"""Simulated campaigns go through ingest like field data; the demo runs end to end."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from workbench.app.config import IngestConfig
from workbench.app.ingest import ingest
from workbench.app.perception import PerceptionConfig
from workbench.app.simulate import run_demo, simulate
from workbench.features import PushConfig
from workbench.sim import SimConfig, truth_path
from workbench.store import Store


@pytest.mark.parametrize("fmt", ["ros1", "ros2-sqlite3", "ros2-mcap", "mcap"])
def test_simulated_bags_ingest_with_zero_health_warnings(tmp_path: Path, fmt: str) -> None:
    [bag] = simulate(1, tmp_path / "bags", fmt, 7, SimConfig(), 1)  # type: ignore[arg-type]
    [res] = ingest([bag], tmp_path / "store", IngestConfig(), perception=PerceptionConfig(),
                   push=PushConfig())
    assert res.status == "ingested"
    assert res.warnings == ()
    assert res.n_obstacles
    assert res.n_pushes
    assert res.n_frames > 5
    assert res.n_wrench > 1000
    tf = Store.open(tmp_path / "store").query("SELECT count(*) AS n FROM tf WHERE static").to_pylist()
    assert tf[0]["n"] >= 1
    truth = json.loads(truth_path(bag.parent, bag.name.split(".")[0]).read_text())
    assert {"rock", "mass_kg", "mu", "slope_rad", "terrain", "force_limit_n", "moved"} <= truth.keys()


def test_the_demo_simulates_ingests_and_summarises(tmp_path: Path) -> None:
    res = run_demo(3, tmp_path / "demo", jobs=1)
    assert [r.status for r in res.ingest_results] == ["ingested"] * 3
    assert len(res.summary) == 3
    assert all(row["health"] == "ok" and row["n_frames"] > 0 for row in res.summary)
    assert set(res.stage_s) == {"simulate", "ingest", "label", "fit", "report"}
    assert res.report is not None
    assert res.report.is_file()
    assert (tmp_path / "demo" / "report.pdf").is_file()
    assert res.n_labelled == 3
    assert res.model is not None
    assert res.model.is_file()
    # run again: the campaign and the store are reused (nothing simulated or ingested again)
    report_mtime = res.report.stat().st_mtime_ns
    stages: list[str] = []
    again = run_demo(3, tmp_path / "demo", jobs=1, on_stage=stages.append)
    assert [r.status for r in again.ingest_results] == ["exists"] * 3
    assert again.bags == res.bags
    # ... and so are the model and the report, made from the very same runs and labels
    assert any("kept" in s for s in stages if "model" in s)
    assert any("kept" in s for s in stages if "report" in s)
    assert again.report == res.report
    assert again.report.stat().st_mtime_ns == report_mtime
    assert again.metrics == res.metrics
    # another label changes what the model is made from: fitted and rendered again
    from workbench.app.label import SetRequest, set_labels

    run_id = res.ingest_results[0].run_id
    assert run_id is not None
    set_labels(tmp_path / "demo" / "store", SetRequest(run_id, note="pushed twice"), author="test")
    stages.clear()
    third = run_demo(3, tmp_path / "demo", jobs=1, on_stage=stages.append)
    assert not any("kept" in s for s in stages)
    assert third.report is not None
    assert third.report.stat().st_mtime_ns != report_mtime


def test_an_old_demo_of_another_campaign_is_refused_with_a_hint_and_replaced_with_fresh(
        tmp_path: Path) -> None:
    from workbench.core import SimError

    out = tmp_path / "demo"
    simulate(1, out / "bags", "ros2-mcap", 5, SimConfig(), 1)  # an older demo: another seed
    (out / "store").mkdir()
    Store.open(out / "store", create=True)
    with pytest.raises(SimError, match=r"holds another campaign .*workbench demo --fresh"):
        run_demo(2, out, jobs=1)
    res = run_demo(2, out, jobs=1, fresh=True)  # the fit needs two runs
    assert [r.status for r in res.ingest_results] == ["ingested"] * 2
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "bags").mkdir()
    (mine / "bags" / "notes.txt").write_text("not a campaign")
    with pytest.raises(SimError, match="not a simulated campaign"):
        run_demo(1, mine, jobs=1, fresh=True)
    assert (mine / "bags" / "notes.txt").is_file()
