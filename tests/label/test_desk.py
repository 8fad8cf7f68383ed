"""The labelling desk: naming runs, validated changes, and run data for the page (trace, cloud)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from factories import make_clouds, make_wrenches, write_bag
from feature_rows import write_features_row

from workbench.app.config import IngestConfig
from workbench.app.ingest import ingest
from workbench.label import LabelDesk, LabelInputError, UnknownRunError, force_trace
from workbench.label.cloud import (
    CLASS_GROUND,
    CLASS_OBSTACLE,
    CLASS_POINT,
    CLASS_TARGET,
    Box3,
    classify_points,
    quaternion_matrix,
)
from workbench.store import TABLES, Store


@pytest.fixture
def desk(store_root: Path) -> LabelDesk:
    return LabelDesk(Store.open(store_root))


def test_a_run_is_found_by_id_prefix_file_name_stem_or_path(desk: LabelDesk) -> None:
    run = next(r for r in desk.runs() if r.name == "uphill_rock2_run002.bag")
    for token in (run.run_id, run.run_id[:6], run.name, run.stem, run.source_path):
        assert desk.resolve(token).run_id == run.run_id


def test_an_unknown_or_too_short_name_is_refused_with_a_hint(desk: LabelDesk) -> None:
    with pytest.raises(UnknownRunError, match="no run 'nope' in the store at "):
        desk.resolve("nope")
    with pytest.raises(UnknownRunError, match="at least 4 characters"):
        desk.resolve(desk.runs()[0].run_id[:2])


def test_a_name_two_runs_share_lists_both_and_asks_for_the_id(tmp_path: Path) -> None:
    for i, folder in enumerate(("day1", "day2")):
        (tmp_path / folder).mkdir()
        write_bag(tmp_path / folder / "flat_rock1_run001.bag", "ros1", make_clouds(1, 50, seed=i),
                  make_wrenches(10, seed=i))
    ingest([tmp_path / "day1", tmp_path / "day2"], tmp_path / "store", IngestConfig())
    desk = LabelDesk(Store.open(tmp_path / "store"))
    with pytest.raises(LabelInputError, match=r"matches 2 runs: .*flat_rock1_run001.bag.*give more"):
        desk.resolve("flat_rock1_run001")
    day2 = next(r for r in desk.runs() if "day2" in r.source_path)
    assert desk.resolve(day2.source_path).run_id == day2.run_id


def test_a_change_is_checked_against_the_vocabulary_and_the_runs(desk: LabelDesk) -> None:
    run_id = desk.runs()[0].run_id
    assert desk.change(run_id, "terrain", "flat").value == "flat"
    with pytest.raises(LabelInputError, match="allowed flat, uphill, downhill"):
        desk.change(run_id, "terrain", "steep")
    with pytest.raises(UnknownRunError):
        desk.change("0" * 24, "terrain", "flat")


def test_the_labelled_runs_are_those_with_terrain_rock_and_outcome(desk: LabelDesk) -> None:
    run_id = desk.runs()[0].run_id
    desk.write([desk.change(run_id, "terrain", "flat"), desk.change(run_id, "rock", "r1")], author="a",
               source="test")
    assert not desk.is_labelled(desk.label(run_id))
    desk.write([desk.change(run_id, "outcome", "unclear")], author="a", source="test")
    assert desk.is_labelled(desk.label(run_id))


def test_thinning_the_force_trace_keeps_its_peak_and_time_order() -> None:
    n = 10_000
    t0 = 1_000_000_000
    force = np.abs(np.sin(np.arange(n) / 300.0))
    force[7_321] = 50.0
    table = pa.table({"topic": ["/ft"] * n, "stamp_ns": t0 + np.arange(n) * 2_000_000,
                      "fx": force, "fy": np.zeros(n), "fz": np.zeros(n)})
    trace = force_trace(table, t0, max_points=500)
    assert trace.n_samples == n
    assert len(trace.t_s) <= 500
    assert trace.force_n.max() == 50.0
    assert trace.t_s[np.argmax(trace.force_n)] == pytest.approx(7_321 * 0.002)
    assert np.all(np.diff(trace.t_s) > 0)


def test_the_trace_of_a_run_is_its_force_magnitude_in_seconds_since_the_run_started(desk: LabelDesk) -> None:
    run = desk.runs()[0]
    trace = desk.trace(run.run_id)
    wrench = desk.store.table("wrench", [run.run_id])
    assert trace.n_samples == run.n_wrench == wrench.num_rows
    assert trace.t_s[0] >= 0
    f = np.sqrt(sum(wrench.column(c).to_numpy() ** 2 for c in ("fx", "fy", "fz")))
    assert trace.force_n.max() == pytest.approx(f.max())


def test_no_push_events_table_or_rows_means_no_marks(desk: LabelDesk) -> None:
    assert desk.push_events(desk.runs()[0].run_id) == []


@pytest.mark.skipif("push_events" not in TABLES, reason="the store has no push_events table yet")
def test_detected_pushes_of_the_plotted_topic_are_marked_on_the_trace(store_root: Path) -> None:
    store = Store.open(store_root)
    desk = LabelDesk(store)
    run = desk.runs()[0]
    assert run.start_ns is not None
    t0 = run.start_ns
    write_features_row(store, run.run_id, "push_events", "push1", topic="/ft_sensor/wrench", event=0,
                   onset_ns=t0 + 100_000_000, peak_ns=t0 + 200_000_000, end_ns=t0 + 300_000_000, f_max_n=12.5,
                   outcome_guess="moved")
    [mark] = desk.push_events(run.run_id, desk.trace(run.run_id).topic)
    assert (mark.onset_ns, mark.peak_ns, mark.f_max_n, mark.outcome_guess) == (
        t0 + 100_000_000, t0 + 200_000_000, 12.5, "moved")
    assert desk.push_events(run.run_id, "/other/wrench") == []
    from workbench.label import create_app

    trace = create_app(desk, author="t").test_client().get(f"/api/runs/{run.run_id}/trace").get_json()
    assert trace["push_events"][0]["onset_s"] == pytest.approx(0.1)


def test_the_cloud_is_shown_in_the_robot_frame_when_a_static_transform_says_how(sim_store: Path) -> None:
    desk = LabelDesk(Store.open(sim_store))
    run = desk.runs()[0]
    cloud = desk.cloud(run.run_id, 0, max_points=10**6)
    assert (cloud.source_frame_id, cloud.frame_id) == ("camera_optical_frame", "base_link")
    raw = desk.store.query(f"SELECT x, y, z FROM clouds WHERE run_id = '{run.run_id}' AND frame_index = 0")
    tf = desk.store.query(f"SELECT * FROM tf WHERE run_id = '{run.run_id}' AND static").to_pylist()[0]
    m = quaternion_matrix((tf["tx"], tf["ty"], tf["tz"]), (tf["qx"], tf["qy"], tf["qz"], tf["qw"]))
    xyz = np.stack([raw.column(c).to_numpy() for c in "xyz"], axis=1)
    assert np.allclose(cloud.xyz, xyz @ m[:3, :3].T + m[:3, 3], atol=1e-5)
    assert set(np.unique(cloud.classes)) == {CLASS_POINT}  # no perception features yet
    assert cloud.target is None
    with pytest.raises(LabelInputError, match="no cloud frame 999"):
        desk.cloud(run.run_id, 999)


def _write_obstacle(store: Store, run_id: str, frame: int, centre: np.ndarray, size: float) -> None:
    write_features_row(store, run_id, "obstacles", "cfg1", topic="/camera/points", frame_index=frame,
                   is_target=True, vpp_class="P", cx=centre[0], cy=centre[1], cz=centre[2], dx=size, dy=size,
                   dz=size, volume_m3=size ** 3)


def test_a_target_obstacle_colours_its_points_and_picks_the_frame_shown(sim_store: Path) -> None:
    store = Store.open(sim_store)
    desk = LabelDesk(store)
    run = desk.runs()[0]
    whole = desk.cloud(run.run_id, 3, max_points=10**6)
    centre = whole.xyz[len(whole.xyz) // 2].astype(np.float64)
    _write_obstacle(store, run.run_id, 3, centre, 0.3)
    cloud = desk.cloud(run.run_id, max_points=10**6)
    assert cloud.frame_index == 3
    inside = (np.abs(cloud.xyz - centre) <= 0.15 + 0.02).all(axis=1)
    assert np.all(cloud.classes[inside] == CLASS_TARGET)
    assert np.all(cloud.classes[~inside] == CLASS_GROUND)
    assert cloud.target is not None
    assert cloud.target["vpp_class"] == "P"
    assert cloud.target["volume_m3"] == pytest.approx(0.027)


def test_points_in_two_boxes_take_the_targets_class() -> None:
    pts = np.array([[0.0, 0, 0], [1.0, 0, 0], [5.0, 5, 5]])
    boxes = [Box3(0.5, 0, 0, 2, 1, 1, is_target=False), Box3(0, 0, 0, 0.5, 0.5, 0.5, is_target=True)]
    assert classify_points(pts, boxes).tolist() == [CLASS_TARGET, CLASS_OBSTACLE, CLASS_GROUND]
    assert classify_points(pts, []).tolist() == [CLASS_POINT] * 3


def test_a_quarter_turn_about_z_maps_x_to_y() -> None:
    s = np.sqrt(0.5)
    m = quaternion_matrix((1.0, 0.0, 0.0), (0.0, 0.0, s, s))
    assert np.allclose(m @ [1.0, 0.0, 0.0, 1.0], [1.0, 1.0, 0.0, 1.0])
