"""Every real bag in ../shared/realbags goes through ingest with the outcome its INDEX predicts."""

from __future__ import annotations

from pathlib import Path

import pytest

from workbench.app.config import IngestConfig
from workbench.app.ingest import IngestResult, ingest
from workbench.app.perception import PerceptionConfig
from workbench.store import Store

REALBAGS = Path(__file__).resolve().parents[2].parent / "shared" / "realbags"


@pytest.fixture(scope="module")
def ingested(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, IngestResult], Path]:
    if not REALBAGS.is_dir():
        pytest.skip(f"{REALBAGS} not present: the real-bag tests need ../shared/realbags")
    store = tmp_path_factory.mktemp("realstore")
    folders = [p for p in sorted(REALBAGS.iterdir()) if p.is_dir() and p.name != "mcap-conformance"]
    results = ingest(folders, store, IngestConfig(), perception=PerceptionConfig())
    return {str(r.path.relative_to(REALBAGS)): r for r in results}, store


def _run(store: Path, run_id: str | None) -> dict[str, object]:
    [row] = Store.open(store).query(f"SELECT * FROM runs WHERE run_id = '{run_id}'").to_pylist()
    return row


Ingested = tuple[dict[str, IngestResult], Path]


def test_every_real_input_gets_a_status_and_nothing_raises(ingested: Ingested) -> None:
    results, _ = ingested
    assert len(results) >= 50
    failed = {k for k, r in results.items() if r.status == "failed"}
    assert failed == {
        "ros1-rosbagjs-fixtures/empty-file.bag",
        *(f"ros2-rosbag2-fixtures/rosbag2_tests/resources/reindex_test_bags/file_compression/"
          f"file_compression_{i}.db3.zstd" for i in range(4)),
        # expected results of `ros2 bag reindex`: metadata.yaml without its storage files
        *(f"ros2-rosbag2-fixtures/rosbag2_tests/resources/reindex_test_bags/target_metadata/{name}"
          for name in ("multiple_files", "file_compression", "message_compression")),
    }
    for key in failed:
        assert "\n" not in results[key].message
        assert key.split("/")[-1] in results[key].message


def test_real_wrench_and_cloud_bags_are_stored_in_full(ingested: Ingested) -> None:
    results, store = ingested
    ft = results["ros1-pnpush-netft/ft_test.bag"]
    assert (ft.status, ft.n_wrench, ft.n_read) == ("ingested", 1340, 6636)
    truck = results["ros2-truck-icp-mcap/outlier.mcap"]
    assert truck.n_frames == 3
    rows = Store.open(store).query(
        f"SELECT n_points, n_valid, time_source FROM frames WHERE run_id = '{truck.run_id}'").to_pylist()
    assert sorted(r["n_valid"] for r in rows) == [35_200, 80_256, 80_256]
    assert all(r["n_valid"] == r["n_points"] and r["time_source"] == "log" for r in rows)  # log times 0
    numpy_bag = results["ros1-ros_numpy/test.bag"]
    assert numpy_bag.n_frames == 1


@pytest.mark.parametrize("bag", [
    "ros2-rosbag2-fixtures/rosbag2_py/test/resources/mcap/talker",
    "ros2-rosbag2-fixtures/rosbag2_py/test/resources/sqlite3/talker",
])
def test_talker_bags_give_all_20_messages_despite_the_qos_mismatch(
        ingested: tuple[dict[str, IngestResult], Path], bag: str) -> None:
    results, store = ingested
    res = results[bag]
    assert res.n_read == 20
    assert _run(store, res.run_id)["n_messages_read"] == 20


def test_truncated_real_bag_is_flagged_damaged(ingested: tuple[dict[str, IngestResult], Path]) -> None:
    results, store = ingested
    res = results["ros1-webviz-fixtures/invalid.bag"]
    assert res.status == "damaged"
    assert _run(store, res.run_id)["health"] == "damaged"


def test_real_point_clouds_go_through_perception_with_finite_features(ingested: Ingested) -> None:
    _, root = ingested
    store = Store.open(root)
    key = PerceptionConfig().key
    with_frames = store.query("SELECT run_id, n_frames FROM runs WHERE n_frames > 0").to_pylist()
    assert len(with_frames) >= 5
    for run in with_frames:
        manifest = store.manifest(run["run_id"], scope_key=key)
        assert manifest["provenance"]["n_frames"] == run["n_frames"]
    numeric = ["cx", "cy", "cz", "dx", "dy", "dz", "volume_m3", "shape_rms", "shape_score", "theta_rad",
               "slope_rad", "g"]
    checks = " AND ".join(f"isfinite({c})" for c in numeric)
    [row] = store.query(f"SELECT count(*) AS n, count(*) FILTER (WHERE {checks}) AS finite, "
                        "count(*) FILTER (WHERE vpp_class IN ('S', 'P', 'O')) AS classed "
                        "FROM obstacles").to_pylist()
    assert row["n"] == row["finite"] == row["classed"]
