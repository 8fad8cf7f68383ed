"""What perception found is kept at ingest: replay and the label page read the store, never a bag."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from workbench.app.config import IngestConfig
from workbench.app.frames import load_target_points
from workbench.app.ingest import ingest
from workbench.app.perception import PerceptionConfig, compute_features
from workbench.app.replay import replay_runs
from workbench.app.simulate import simulate
from workbench.label import LabelDesk
from workbench.replay import ReplayParams
from workbench.sim import SimConfig
from workbench.store import Store


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Three simulated runs ingested with features; then the bags are moved away and only their
    ``.truth.json`` sidecars are left where the bags were."""
    out = tmp_path_factory.mktemp("nobags")
    bags = simulate(3, out / "bags", "ros2-mcap", 3, SimConfig(), 1)
    ingest(bags, out / "store", IngestConfig(), jobs=1, perception=PerceptionConfig())
    moved = out / "moved"
    (out / "bags").rename(moved)
    (out / "bags").mkdir()
    for sidecar in moved.glob("*.truth.json"):
        shutil.copy2(sidecar, out / "bags" / sidecar.name)
    assert not any(p.suffix == ".mcap" or p.is_dir() for p in (out / "bags").iterdir())
    return out / "store", moved


@pytest.mark.slow
def test_cloud_and_truth_replays_run_with_the_bags_gone(campaign: tuple[Path, Path]) -> None:
    store, _ = campaign
    cloud = replay_runs(store, None, ReplayParams())
    assert [o.status for o in cloud if o.status != "no_target"] == ["ok"] * sum(
        o.status != "no_target" for o in cloud), [o.message for o in cloud]
    assert any(o.status == "ok" for o in cloud)
    truth = replay_runs(store, None, ReplayParams(), truth=True)
    assert [o.status for o in truth] == ["ok"] * len(truth), [o.message for o in truth]


@pytest.mark.slow
def test_the_label_page_shows_every_run_with_the_bags_gone(campaign: tuple[Path, Path]) -> None:
    store, _ = campaign
    desk = LabelDesk(Store.open(store))
    for run_id in Store.open(store, readonly=True).run_ids():
        frame = desk.cloud(run_id)
        assert frame.xyz.shape[0] > 0
        assert frame.xyz.shape[1] == 3


@pytest.mark.slow
def test_features_with_a_new_config_still_need_the_bags_and_say_so(campaign: tuple[Path, Path]) -> None:
    store, _ = campaign
    results = compute_features(store, PerceptionConfig(), force=True)
    assert {r.status for r in results} == {"failed"}
    assert all("not found" in r.message for r in results)


def test_target_points_are_the_target_and_ground_of_the_last_target_frame(
        campaign: tuple[Path, Path]) -> None:
    store_root, _ = campaign
    store = Store.open(store_root, readonly=True)
    key = PerceptionConfig().key
    found = 0
    for run_id in store.run_ids():
        points = load_target_points(store, run_id, key)
        targets = store.query(f"SELECT max(frame_index) AS f FROM obstacles WHERE run_id = '{run_id}' "
                              "AND is_target").to_pylist()[0]["f"]
        if targets is None:
            assert points is None
            continue
        found += 1
        assert points is not None
        assert points.frame_index == targets
        assert set(np.unique(points.labels).tolist()) <= {points.target, -1}
        assert (points.labels == points.target).sum() > 20
        assert (points.labels == -1).sum() > 100
        rock = points.points_m[points.labels == points.target].mean(axis=0)
        [row] = store.query(f"SELECT cx, cy, cz FROM obstacles WHERE run_id = '{run_id}' AND is_target "
                            f"AND frame_index = {targets}").to_pylist()
        assert np.allclose(rock, [row["cx"], row["cy"], row["cz"]], atol=1e-3)
    assert found >= 2


def test_target_points_are_the_same_whether_frames_were_perceived_here_or_in_workers(tmp_path: Path) -> None:
    bags = simulate(1, tmp_path / "bags", "ros2-mcap", 5, SimConfig(), 1)
    here, pool = tmp_path / "here", tmp_path / "pool"
    ingest(bags, here, IngestConfig(), jobs=1, perception=PerceptionConfig())
    ingest(bags, pool, IngestConfig(), jobs=2, perception=PerceptionConfig())  # one bag: frames in 2 workers
    key = PerceptionConfig().key
    a = Store.open(here, readonly=True).table("target_points", scope_key=key)
    b = Store.open(pool, readonly=True).table("target_points", scope_key=key)
    assert a.num_rows > 0
    assert a.equals(b)
