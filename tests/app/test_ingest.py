"""Ingest round trips: bags written by the real writer libraries come back from the store intact."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from factories import FORMATS, bag_name, make_clouds, make_wrenches, write_bag

from workbench.app.config import IngestConfig
from workbench.app.ingest import ingest
from workbench.store import Store

EXACT_VIEW = IngestConfig(view_voxel_m=1e-7, view_max_points=10**7)


@pytest.mark.parametrize("fmt", FORMATS)
def test_a_bag_comes_back_from_the_store_with_identical_points_and_wrenches(tmp_path: Path, fmt: str) -> None:
    clouds = make_clouds(4, 500, seed=3, nan_every=9)
    wrenches = make_wrenches(120, seed=3)
    bag = write_bag(tmp_path / bag_name(fmt), fmt, clouds, wrenches)

    [res] = ingest([bag], tmp_path / "store", EXACT_VIEW)

    assert res.status == "ingested", res
    store = Store.open(tmp_path / "store")
    frames = store.query("SELECT * FROM frames ORDER BY frame_index").to_pylist()
    assert [f["n_points"] for f in frames] == [500] * 4
    assert [f["n_valid"] for f in frames] == [int(np.isfinite(c.xyz).all(axis=1).sum()) for c in clouds]
    assert [f["stamp_ns"] for f in frames] == [c.stamp_ns for c in clouds]
    for f, c in zip(frames, clouds, strict=True):
        valid = c.xyz[np.isfinite(c.xyz).all(axis=1)]
        view = store.query(f"SELECT x, y, z FROM clouds WHERE frame_index = {f['frame_index']}")
        got = np.column_stack([view.column(k).to_numpy() for k in "xyz"]).astype(np.float32)
        assert got.shape == valid.shape
        np.testing.assert_array_equal(np.sort(got, axis=0), np.sort(valid, axis=0))
        assert f["x_min"] == pytest.approx(float(valid[:, 0].min()))
        assert f["z_max"] == pytest.approx(float(valid[:, 2].max()))
    wr = store.query("SELECT * FROM wrench ORDER BY stamp_ns").to_pylist()
    assert len(wr) == len(wrenches)
    for row, w in zip(wr, wrenches, strict=True):
        assert row["stamp_ns"] == w.stamp_ns
        assert (row["fx"], row["fy"], row["fz"]) == w.force
        assert (row["tx"], row["ty"], row["tz"]) == w.torque
    [run] = store.query("SELECT * FROM runs").to_pylist()
    assert run["n_frames"] == 4
    assert run["n_wrench"] == 120
    assert run["n_messages_read"] == 124
    assert run["health"] == "ok", run["warnings"]


def test_reingesting_the_same_bag_is_a_no_op_and_force_redoes_it(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "a.bag", "ros1", make_clouds(2, 50), make_wrenches(10))
    store = tmp_path / "store"
    [first] = ingest([bag], store, IngestConfig())
    [again] = ingest([bag], store, IngestConfig())
    [forced] = ingest([bag], store, IngestConfig(), force=True)
    assert (first.status, again.status, forced.status) == ("ingested", "exists", "ingested")
    assert first.run_id == again.run_id == forced.run_id
    assert Store.open(store).query("SELECT count(*) AS n FROM frames").to_pylist() == [{"n": 2}]


def test_a_copy_of_a_bag_under_another_name_is_the_same_run(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "a.bag", "ros1", make_clouds(1, 20), make_wrenches(5))
    copy = tmp_path / "copy.bag"
    copy.write_bytes(bag.read_bytes())
    results = ingest([bag, copy], tmp_path / "store", IngestConfig())
    assert [r.status for r in results] == ["ingested", "exists"]


def test_a_bag_without_selected_topics_is_catalogued_with_a_warning(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "empty.bag", "ros1", [], [])
    [res] = ingest([bag], tmp_path / "store", IngestConfig())
    assert res.status == "ingested"
    assert any("no PointCloud2 or WrenchStamped" in w for w in res.warnings)
    [run] = Store.open(tmp_path / "store").query("SELECT n_frames, health FROM runs").to_pylist()
    assert run == {"n_frames": 0, "health": "warnings"}


def test_time_source_falls_back_to_log_time_when_header_stamps_are_zero(tmp_path: Path) -> None:
    clouds = make_clouds(2, 10)
    wrenches = make_wrenches(3)
    for c in clouds:
        c.log_ns, c.stamp_ns = c.stamp_ns + 5, 0
    for w in wrenches:
        w.log_ns = w.stamp_ns + 7
    bag = write_bag(tmp_path / "zero.mcap", "mcap-ros2", clouds, wrenches)
    ingest([bag], tmp_path / "store", IngestConfig())
    store = Store.open(tmp_path / "store")
    topics = store.query("SELECT topic, time_source FROM topics ORDER BY topic").to_pylist()
    assert topics == [{"topic": "/camera/points", "time_source": "log"},
                      {"topic": "/ft_sensor/wrench", "time_source": "header"}]
    frames = store.query("SELECT stamp_ns, log_time_ns FROM frames ORDER BY frame_index").to_pylist()
    assert [f["stamp_ns"] for f in frames] == [c.log_ns for c in clouds]
    wr = store.query("SELECT stamp_ns, log_time_ns FROM wrench ORDER BY stamp_ns").to_pylist()
    assert [r["stamp_ns"] for r in wr] == [w.stamp_ns for w in wrenches]
    assert [r["log_time_ns"] for r in wr] == [w.log_ns for w in wrenches]


@pytest.mark.parametrize("fmt", ["mcap-ros2", "ros1"])
def test_the_stored_tables_do_not_depend_on_when_the_viewing_copy_is_flushed(
    tmp_path: Path, fmt: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    import workbench.app.runsink as runsink_module

    bag = write_bag(tmp_path / bag_name(fmt), fmt, make_clouds(6, 400, seed=5, nan_every=7),
                    make_wrenches(90, seed=5))
    # The 40th wrench sample (before the second frame) opens the run; frames go out in batches too.
    config = IngestConfig(batch_rows=40)
    ingest([bag], tmp_path / "whole", config)
    monkeypatch.setattr(runsink_module, "_CLOUD_FLUSH_POINTS", 1)  # every frame, once the run id is known
    ingest([bag], tmp_path / "eager", config)
    whole, eager = Store.open(tmp_path / "whole"), Store.open(tmp_path / "eager")
    for table in ("frames", "clouds", "wrench", "topics"):
        assert whole.table(table).equals(eager.table(table)), table
    assert eager.table("clouds").num_rows > 0
