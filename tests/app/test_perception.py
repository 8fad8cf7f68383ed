"""Perception in ingest and `workbench features`: simulated campaigns behave as in the study."""

from __future__ import annotations

from pathlib import Path

import pytest

from workbench.app.config import IngestConfig
from workbench.app.ingest import ingest
from workbench.app.perception import PerceptionConfig, compute_features
from workbench.app.simulate import simulate
from workbench.sim import SimConfig
from workbench.store import Store

COLUMNS = "run_id, frame_index, stamp_ns, obstacle, is_target, cx, cy, volume_m3, theta_rad, vpp_class"


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """18 simulated runs: every rock of the study's table, uphill, flat and downhill."""
    out = tmp_path_factory.mktemp("campaign")
    return simulate(18, out, "ros2-mcap", 3, SimConfig(), 2)


@pytest.mark.slow
def test_features_computed_at_ingest_equal_features_recomputed_later(campaign: list[Path],
                                                                     tmp_path: Path) -> None:
    bags = campaign[:3]
    cfg = PerceptionConfig()
    ingest(bags, tmp_path / "a", IngestConfig(), perception=cfg)
    ingest(bags, tmp_path / "b", IngestConfig(), perception=None)
    assert Store.open(tmp_path / "b").query("SELECT count(*) AS n FROM obstacles").to_pylist() == [{"n": 0}]
    results = compute_features(tmp_path / "b", cfg)
    assert [r.status for r in results] == ["computed"] * 3
    sql = f"SELECT {COLUMNS}, config_hash FROM obstacles ORDER BY run_id, frame_index, obstacle"
    rows_a = Store.open(tmp_path / "a").query(sql).to_pylist()
    rows_b = Store.open(tmp_path / "b").query(sql).to_pylist()
    assert rows_a
    assert rows_a == rows_b
    assert {r["config_hash"] for r in rows_a} == {cfg.key}
    again = compute_features(tmp_path / "b", cfg)
    assert [r.status for r in again] == ["exists"] * 3


@pytest.mark.slow
def test_reingesting_a_run_stored_without_features_adds_them(campaign: list[Path], tmp_path: Path) -> None:
    bag = campaign[:1]
    ingest(bag, tmp_path / "s", IngestConfig(), perception=None)
    [res] = ingest(bag, tmp_path / "s", IngestConfig(), perception=PerceptionConfig())
    assert res.status == "exists"
    assert "features computed" in res.message
    n = Store.open(tmp_path / "s").query("SELECT count(*) AS n FROM obstacles WHERE is_target").to_pylist()
    assert n[0]["n"] > 0


@pytest.mark.slow
def test_simulated_campaign_reproduces_the_studys_observations(campaign: list[Path], tmp_path: Path) -> None:
    import json
    import math

    import numpy as np

    ingest(campaign, tmp_path / "s", IngestConfig(), jobs=2, perception=PerceptionConfig())
    store = Store.open(tmp_path / "s")
    rows = store.query(
        "SELECT r.source_path, median(o.theta_rad) AS theta, median(o.volume_m3) AS volume, "
        "median(o.theta_rad) FILTER (o.n_surface > 0) AS theta_surface "
        "FROM obstacles o JOIN runs r USING (run_id) WHERE o.is_target GROUP BY ALL").to_pylist()
    truth = {}
    for bag in campaign:
        name = bag.name.split(".")[0]
        truth[name] = json.loads((bag.parent / f"{name}.truth.json").read_text())
    by_terrain: dict[str, list[float]] = {"uphill": [], "flat": [], "downhill": []}
    by_mass: list[tuple[float, float]] = []
    slopes: list[tuple[float, float]] = []  # (true, perceived) slope along the push, uphill positive
    resolved: dict[str, bool] = {name: False for name, t in truth.items() if t["mass_kg"] >= 0.75}
    for row in rows:
        name = Path(row["source_path"]).name.split(".")[0]
        t = truth[name]
        by_terrain[t["terrain"]].append(row["theta"])
        by_mass.append((t["mass_kg"], row["volume"]))
        if row["theta_surface"] is not None:  # frames with no surface points use the frame's ground normal
            slopes.append((t["slope_rad"], row["theta_surface"] - math.pi / 2))
            if name in resolved:
                resolved[name] = True
    # Every rock of 0.78 kg and more (15 of the 18 runs) is found as the target with surface points
    # under it, in each of its runs (at least 10 of about 20 frames each, MuJoCo 4.0.1 and 4.2.0). The
    # 0.5 kg rock (6 x 7 x 10 cm) is at the 200 x 170 camera's limit (README, known limits) and where
    # it settles is chaotic: 4.0.1 found it in 3 runs (surface in 2), 4.2.0 in 1 (surface in none).
    assert len(resolved) == 15
    assert all(resolved.values()), [name for name, ok in resolved.items() if not ok]
    mean = {k: sum(v) / len(v) for k, v in by_terrain.items()}
    assert mean["uphill"] > mean["flat"] > mean["downhill"]
    assert abs(mean["flat"] - math.pi / 2) < math.radians(3)
    # volume ranks follow rock size (mass): the heaviest third is larger than the lightest third
    by_mass.sort()
    light = [v for _, v in by_mass[: len(by_mass) // 3]]
    heavy = [v for _, v in by_mass[-len(by_mass) // 3:]]
    assert min(heavy) > max(light)
    # each run's perceived slope follows the simulator's. On this campaign the robust, growing surface
    # gives r = 0.999 and at most 0.9 degrees off; the plain plane through the 1.5 times footprint gave
    # r = 0.93 and up to 10.6 degrees off (small rocks seen from afar have a few dozen surface points)
    true, seen = np.array(slopes).T
    assert np.corrcoef(true, seen)[0, 1] > 0.98
    assert np.max(np.abs(seen - true)) < math.radians(3.0)


@pytest.mark.slow
def test_two_feature_configurations_coexist_in_one_store(campaign: list[Path], tmp_path: Path) -> None:
    from workbench.app.perception import load_perception_config

    paper, study = load_perception_config(None), load_perception_config(None, "study-code")
    ingest(campaign[:2], tmp_path / "s", IngestConfig(), perception=paper)
    compute_features(tmp_path / "s", study)
    rows = Store.open(tmp_path / "s").query(
        "SELECT config_hash, count(DISTINCT run_id) AS runs FROM obstacles GROUP BY 1 ORDER BY 1").to_pylist()
    assert sorted(r["config_hash"] for r in rows) == sorted([paper.key, study.key])
    assert all(r["runs"] == 2 for r in rows)
