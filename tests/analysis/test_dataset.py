"""The training table: one row per frame with the target obstacle's features and the run's labels
and f_max; invalid runs, runs without a target and runs without a push are left out (and said so)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from pushdata import (
    FEATURES_HASH,
    PUSH_HASH,
    T0_NS,
    linear_campaign,
    store_campaign,
    write_obstacles,
    write_push_events,
    write_run,
)

from workbench.analysis import DATASET_COLUMNS, DatasetConfig, build_dataset, export_dataset
from workbench.core.errors import AnalysisError
from workbench.features.push import PushConfig
from workbench.store import LabelChange


@pytest.fixture
def campaign_store(tmp_path: Path):
    campaign = linear_campaign(6, 4, seed=3, jitter=0.1)
    store, ids = store_campaign(tmp_path / "store", campaign)
    return store, ids, campaign


def test_every_frame_of_a_run_is_a_row_labelled_with_the_runs_f_max(campaign_store) -> None:
    store, ids, campaign = campaign_store
    ds = build_dataset(store)
    assert ds.table.column_names == list(DATASET_COLUMNS)
    assert ds.n_rows == 6 * 4
    assert ds.run_ids == tuple(ids)
    assert (ds.features_hash, ds.push_hash) == (FEATURES_HASH, ds.push_hash)
    rows = ds.table.to_pylist()
    for i, run_id in enumerate(ids):
        mine = [r for r in rows if r["run_id"] == run_id]
        assert [r["frame_index"] for r in mine] == [0, 1, 2, 3]
        assert all(r["f_max_n"] == pytest.approx(campaign.f_max_n[i]) for r in mine)
        assert [r["volume_m3"] for r in mine] == pytest.approx(campaign.frame_features[i, :, 6].tolist())
        assert all(r["obstacle"] == 0 for r in mine)  # the target, not the clutter beside it


def test_terrain_and_rock_are_inferred_from_the_bag_names_without_labels(campaign_store) -> None:
    store, _ids, _c = campaign_store
    rows = build_dataset(store).table.to_pylist()
    assert {(r["run_id"], r["terrain"], r["rock"]) for r in rows} >= {("run0000", "uphill", "rock0"),
                                                                      ("run0004", "flat", "rock4")}
    assert {r["label_source"] for r in rows} == {"name"}
    assert {r["outcome_source"] for r in rows} == {"push_guess"}


def test_runs_labelled_invalid_are_left_out_and_labels_override_names(campaign_store) -> None:
    store, ids, _c = campaign_store
    store.labels.write([LabelChange(ids[1], "valid", False), LabelChange(ids[2], "terrain", "downhill"),
                        LabelChange(ids[2], "outcome", "moved")], author="test", source="test")
    ds = build_dataset(store)
    assert ids[1] not in ds.run_ids
    assert ds.dropped["invalid"] == (ids[1],)
    assert ds.labels_view
    row = next(r for r in ds.table.to_pylist() if r["run_id"] == ids[2])
    assert (row["terrain"], row["outcome"], row["outcome_source"], row["label_source"]) == \
        ("downhill", "moved", "labels", "labels")


def test_a_labelled_push_window_picks_the_push_whose_peak_lies_inside_it(tmp_path: Path) -> None:
    store, ids = store_campaign(tmp_path / "s", linear_campaign(2, 2, seed=1))
    store.delete_run(ids[0], PUSH_HASH)
    write_push_events(store, ids[0], [30.0, 12.0], peak_ns=[T0_NS + 1 * 10**9, T0_NS + 5 * 10**9])
    assert _f_max(build_dataset(store), ids[0]) == 30.0
    store.labels.write([LabelChange(ids[0], "window", (T0_NS + 4 * 10**9, T0_NS + 6 * 10**9))],
                       author="test", source="test")
    assert _f_max(build_dataset(store), ids[0]) == 12.0


def _f_max(ds, run_id: str) -> float:
    return next(r["f_max_n"] for r in ds.table.to_pylist() if r["run_id"] == run_id)


def test_runs_without_a_target_obstacle_or_a_push_are_reported_not_kept(tmp_path: Path) -> None:
    store, ids = store_campaign(tmp_path / "s", linear_campaign(2, 3, seed=2))
    write_run(store, "no-target", "/d/flat_rock1.bag", wrench=None)
    frames = linear_campaign(1, 3, seed=5).frame_features[0]
    write_obstacles(store, "no-target", frames, with_clutter=True)
    with store.begin_run("no-target", scope_key=FEATURES_HASH, force=True) as w:
        w.append("obstacles", {**_clutter_only(frames)})
        w.commit()
    write_push_events(store, "no-target", [5.0])
    write_run(store, "no-push", "/d/flat_rock2.bag", wrench=None)
    write_obstacles(store, "no-push", frames)
    write_push_events(store, "no-push", [])
    write_run(store, "not-computed", "/d/flat_rock3.bag", wrench=None)
    write_obstacles(store, "not-computed", frames)
    ds = build_dataset(store)
    assert ds.run_ids == tuple(ids)
    assert ds.dropped["no_target_obstacle"] == ("no-target",)
    assert ds.dropped["no_push"] == ("no-push",)
    assert ds.dropped["push_not_computed"] == ("not-computed",)


def _clutter_only(frames: np.ndarray) -> dict[str, object]:
    from workbench.analysis import FEATURE_COLUMNS

    n = frames.shape[0]
    cols: dict[str, object] = {"stamp_ns": np.arange(n) + T0_NS, "frame_index": np.arange(n),
                               "topic": "/camera/points", "obstacle": np.ones(n, dtype=np.int64),
                               "is_target": np.zeros(n, dtype=bool), "vpp_class": "P"}
    cols.update({c: frames[:, j] for j, c in enumerate(FEATURE_COLUMNS)})
    return cols


def test_another_push_config_reads_other_push_events(campaign_store) -> None:
    store, _ids, _c = campaign_store
    with pytest.raises(AnalysisError, match="push_not_computed: 6"):
        build_dataset(store, DatasetConfig(push=PushConfig(min_force_n=1.0)))


def test_a_store_without_features_or_runs_is_a_clear_error(tmp_path: Path) -> None:
    from workbench.store import Store

    empty = Store.open(tmp_path / "empty", create=True)
    with pytest.raises(AnalysisError, match="no runs"):
        build_dataset(empty)
    write_run(empty, "r", "/d/x.bag", wrench=None)
    with pytest.raises(AnalysisError, match="no obstacle features"):
        build_dataset(empty)
    with pytest.raises(AnalysisError, match="no obstacle features under config 'abc'"):
        build_dataset(empty, DatasetConfig(features_hash="abc"))


@pytest.mark.parametrize("fmt", ["parquet", "csv", "json"])
def test_the_dataset_exports_like_every_other_table(campaign_store, tmp_path: Path, fmt: str) -> None:
    store, _ids, _c = campaign_store
    ds = build_dataset(store)
    out = tmp_path / f"dataset.{fmt}"
    assert export_dataset(ds.table, fmt, out) == ds.n_rows  # type: ignore[arg-type]
    if fmt == "parquet":
        assert pq.read_table(out).equals(ds.table)
    elif fmt == "json":
        rows = json.loads(out.read_text())
        assert len(rows) == ds.n_rows
        assert rows[0]["run_id"] == "run0000"
    else:
        lines = out.read_text().splitlines()
        assert len(lines) == ds.n_rows + 1
        assert lines[0].split(",")[0] == '"run_id"'
