"""``export-mcap`` on a simulated campaign: the MCAP read back with the ``mcap`` library and the
protobuf decoder (and the Rerun recording with Rerun's own reader) holds what the store holds."""

from __future__ import annotations

import json
import math
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from workbench.app.config import IngestConfig
from workbench.app.export import ExportResult, ExportSetup, export_runs
from workbench.app.ingest import ingest
from workbench.app.model import fit_model, predict
from workbench.app.perception import PerceptionConfig
from workbench.app.simulate import simulate
from workbench.sim import SimConfig
from workbench.store import LabelChange, Store
from workbench.viewer import CHANNELS, FORCE_NAMES, LAYOUT_FILE, VPP_RGBA

ROBOT = "base_link"


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two simulated pushes ingested with features and push events, labelled, a model fitted on them
    and its predictions stored."""
    root = tmp_path_factory.mktemp("viewer")
    bags = simulate(2, root / "bags", "ros2-mcap", 3, SimConfig(), 2)
    ingest(bags, root / "store", IngestConfig(), jobs=2, perception=PerceptionConfig())
    st = Store.open(root / "store")
    ids = st.run_ids()
    st.labels.write([LabelChange(r, "terrain", "uphill") for r in ids]
                    + [LabelChange(ids[0], "note", "pushed twice?")], author="test", source="test")
    fit_model(root / "store")
    predict(root / "store", run_ids=ids)
    return root / "store"


@pytest.fixture(scope="module")
def exported(store: Path, tmp_path_factory: pytest.TempPathFactory) -> ExportResult:
    out = tmp_path_factory.mktemp("mcap")
    return export_runs(store, ExportSetup(runs=tuple(Store.open(store).run_ids()), out=out))


def _read(path: Path) -> tuple[dict[str, str], dict[str, list[tuple[int, Any]]], dict[str, dict[str, str]]]:
    """Schema name per topic, (log time, decoded message) per topic, metadata records by name."""
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        schemas = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
        messages: dict[str, list[tuple[int, Any]]] = defaultdict(list)
        for _schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            messages[channel.topic].append((message.log_time, decoded))
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return schemas, messages, metadata


def _by_run(exported: ExportResult) -> dict[str, Path]:
    return {r.run_id: r.path for r in exported.exported}


def _ns(stamp: Any) -> int:
    return int(stamp.ToNanoseconds())


def _frames(store: Path, run_id: str) -> list[dict[str, Any]]:
    rows = Store.open(store).table("frames", [run_id]).to_pylist()
    return sorted(rows, key=lambda r: r["stamp_ns"])


def test_one_mcap_per_run_named_after_its_bag_and_the_layout_beside_them(store: Path,
                                                                         exported: ExportResult) -> None:
    names = {r.run_id: Path(r.source_path).name for r in Store.open(store).run_names()}
    assert {r.path.name for r in exported.exported} == {f"{n}.mcap" for n in names.values()}
    assert exported.layout == exported.exported[0].path.parent / LAYOUT_FILE
    assert exported.skipped == ()


def test_every_channel_has_a_foxglove_schema_and_every_message_decodes(exported: ExportResult) -> None:
    for path in _by_run(exported).values():
        schemas, messages, _ = _read(path)
        assert set(schemas) == set(CHANNELS.values())
        assert all(name.startswith("foxglove.") for name in schemas.values()), schemas
        for topic, items in messages.items():
            assert items, topic
            assert all(type(m).DESCRIPTOR.full_name == schemas[topic] for _, m in items)


def test_one_pointcloud_and_one_scene_update_per_stored_frame_at_the_frames_stamps(
        store: Path, exported: ExportResult) -> None:
    for run_id, path in _by_run(exported).items():
        _, messages, _ = _read(path)
        stamps = [int(f["stamp_ns"]) for f in _frames(store, run_id)]
        assert len(stamps) > 10
        for topic in (CHANNELS["cloud"], CHANNELS["obstacles"]):
            assert [t for t, _ in messages[topic]] == stamps
        assert [_ns(m.timestamp) for _, m in messages[CHANNELS["cloud"]]] == stamps
        for t, update in messages[CHANNELS["obstacles"]]:
            assert [(d.type, _ns(d.timestamp)) for d in update.deletions] == [(1, t)]  # ALL, then the frame's
            assert all(_ns(e.timestamp) == t and e.frame_id == ROBOT for e in update.entities)


def test_the_boxes_are_the_obstacles_rows_coloured_by_class_with_the_target_highlighted(
        store: Path, exported: ExportResult) -> None:
    st = Store.open(store)
    model_id = st.models.latest().model_id  # type: ignore[union-attr]
    for run_id, path in _by_run(exported).items():
        _, messages, metadata = _read(path)
        assert metadata["workbench"]["model_id"] == model_id
        rows = st.table("obstacles", [run_id]).to_pylist()
        preds = {(p["frame_index"], p["obstacle"]): p
                 for p in st.table("predictions", [run_id], scope_key=model_id).to_pylist()}
        by_stamp = defaultdict(list)
        for r in rows:
            by_stamp[r["stamp_ns"]].append(r)
        n_targets = 0
        for t, update in messages[CHANNELS["obstacles"]]:
            want = sorted(by_stamp.get(t, []), key=lambda r: r["obstacle"])
            got = sorted(update.entities, key=lambda e: e.id)
            assert [e.id for e in got] == [f"obstacle-{r['obstacle']}" for r in want]
            for e, r in zip(got, want, strict=True):
                [cube] = e.cubes
                p = cube.pose.position
                assert (p.x, p.y, p.z) == (r["cx"], r["cy"], r["cz"])
                assert (cube.size.x, cube.size.y, cube.size.z) == (r["dx"], r["dy"], r["dz"])
                rgb = VPP_RGBA[r["vpp_class"]][:3]
                assert (cube.color.r, cube.color.g, cube.color.b) == pytest.approx(rgb)
                meta = {kv.key: kv.value for kv in e.metadata}
                assert meta == {"vpp_class": r["vpp_class"], "is_target": str(r["is_target"]).lower()}
                [text] = e.texts
                assert f"VPP {r['vpp_class']}" in text.text
                assert f"g {r['g']:.3f}" in text.text
                assert len(e.lines) == (1 if r["is_target"] else 0)  # the target's outline
                if r["is_target"]:
                    n_targets += 1
                    pred = preds[(r["frame_index"], r["obstacle"])]
                    assert f"F {pred['f_pred_n']:.1f}" in text.text
                    assert f"P(push) {pred['p_pushable']:.2f}" in text.text
                n = np.array([r["nx"], r["ny"], r["nz"]])
                if np.isfinite(n).all():
                    [arrow] = e.arrows
                    q = arrow.pose.orientation
                    assert _rotate_x((q.x, q.y, q.z, q.w)) == pytest.approx(n / np.linalg.norm(n), abs=1e-9)
                    assert arrow.pose.position.z == pytest.approx(r["cz"] - r["dz"] / 2)
        assert n_targets > 0


def _rotate_x(q: tuple[float, float, float, float]) -> list[float]:
    """The unit x axis rotated by the quaternion (x, y, z, w)."""
    x, y, z, w = q
    return [1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)]


def _points(cloud: Any) -> np.ndarray:
    fields = {f.name: f for f in cloud.fields}
    kinds = {7: "<f4", 1: "u1", 6: "<i4"}
    dtype = np.dtype({"names": list(fields), "formats": [kinds[f.type] for f in fields.values()],
                      "offsets": [f.offset for f in fields.values()], "itemsize": cloud.point_stride})
    return np.frombuffer(cloud.data, dtype=dtype)


def test_the_cloud_is_the_viewing_copy_in_the_robot_frame_coloured_by_obstacle(
        store: Path, exported: ExportResult) -> None:
    st = Store.open(store)
    for run_id, path in _by_run(exported).items():
        _, messages, _ = _read(path)
        clouds = st.table("clouds", [run_id])
        sizes = Counter(clouds.column("stamp_ns").to_pylist())
        targets = {r["stamp_ns"]: r for r in st.table("obstacles", [run_id]).to_pylist() if r["is_target"]}
        inside = 0
        for t, cloud in messages[CHANNELS["cloud"]]:
            assert cloud.frame_id == ROBOT
            pts = _points(cloud)
            assert len(pts) == sizes[t]
            assert set(np.unique(pts["alpha"]).tolist()) == {255}
            r = targets.get(t)
            if r is None:
                continue
            mine = pts[pts["obstacle"] == r["obstacle"]]
            xyz = np.column_stack([mine["x"], mine["y"], mine["z"]])
            half = np.array([r["dx"], r["dy"], r["dz"]]) / 2 + 0.02
            assert (np.abs(xyz - [r["cx"], r["cy"], r["cz"]]) <= half + 1e-6).all()
            inside += len(mine)
            ground = pts[pts["obstacle"] == -1]
            colours = np.column_stack([ground["red"], ground["green"], ground["blue"]])
            assert len({tuple(c) for c in colours}) == 1
        assert inside >= 20  # the rock's own points land in its box: the tf carried them right


def test_force_is_a_plottable_topic_with_fx_fy_fz_and_magnitude(store: Path, exported: ExportResult) -> None:
    st = Store.open(store)
    for run_id, path in _by_run(exported).items():
        _, messages, _ = _read(path)
        w = st.table("wrench", [run_id]).to_pylist()
        w.sort(key=lambda r: r["stamp_ns"])
        got = messages[CHANNELS["force"]]
        assert [t for t, _ in got] == [r["stamp_ns"] for r in w]
        for (t, m), r in zip(got[::97], w[::97], strict=True):
            assert _ns(m.timestamp) == t
            assert [j.name for j in m.joints] == list(FORCE_NAMES)
            assert [j.effort for j in m.joints] == [r["fx"], r["fy"], r["fz"],
                                                    pytest.approx(math.hypot(r["fx"], r["fy"], r["fz"]))]


def test_tf_push_events_and_labels_are_in_the_file(store: Path, exported: ExportResult) -> None:
    st = Store.open(store)
    for run_id, path in _by_run(exported).items():
        _, messages, metadata = _read(path)
        tf = st.table("tf", [run_id]).to_pylist()
        written = [(ft.parent_frame_id, ft.child_frame_id, _ns(ft.timestamp), ft.translation.x)
                   for topic in ("/tf", "/tf_static") for _, m in messages[topic] for ft in m.transforms]
        assert sorted(written) == sorted((r["parent_frame"], r["child_frame"], r["stamp_ns"], r["tx"])
                                         for r in tf)
        pushes = st.table("push_events", [run_id]).to_pylist()
        assert pushes
        events = messages[CHANNELS["events"]]
        marks = [t for p in pushes for t in (p["onset_ns"], p["peak_ns"], p["end_ns"])]
        assert [t for t, _ in events] == sorted(marks)
        assert "peak f_max" in events[1][1].message
        assert len(metadata["push_events"]) == len(pushes)
        label = st.labels.label(run_id)
        assert metadata["labels"]["terrain"] == label.terrain == "uphill"
        [(_, log)] = messages[CHANNELS["labels"]]
        assert "terrain=uphill" in log.message
    noted = [_read(p)[2]["labels"] for p in _by_run(exported).values()]
    assert {"pushed twice?"} == {m.get("note") for m in noted} - {None}


def test_the_layout_has_a_3d_panel_on_the_exported_topics_and_a_force_plot(exported: ExportResult) -> None:
    assert exported.layout is not None
    doc = json.loads(exported.layout.read_text(encoding="utf-8"))
    panels = doc["configById"]
    [three_d] = [v for k, v in panels.items() if k.startswith("3D!")]
    [plot] = [v for k, v in panels.items() if k.startswith("Plot!")]
    assert three_d["followTf"] == ROBOT
    schemas, _, _ = _read(exported.exported[0].path)
    assert set(three_d["topics"]) <= set(schemas)
    assert {p["value"].split(".")[0] for p in plot["paths"]} == {CHANNELS["force"]}
    assert [p["label"] for p in plot["paths"]] == ["fx", "fy", "fz", "|f|"]


def test_the_same_run_gives_the_same_bytes_and_full_gives_every_valid_point(
        store: Path, exported: ExportResult, tmp_path: Path) -> None:
    run_id, path = next(iter(_by_run(exported).items()))
    again = export_runs(store, ExportSetup(runs=(run_id,), out=tmp_path / "again"))
    assert again.exported[0].path.read_bytes() == path.read_bytes()
    full = export_runs(store, ExportSetup(runs=(run_id,), out=tmp_path / "full", full=True))
    _, messages, metadata = _read(full.exported[0].path)
    assert metadata["workbench"]["clouds"] == "full resolution"
    n_valid = [int(f["n_valid"]) for f in _frames(store, run_id)]
    assert [len(_points(c)) for _, c in messages[CHANNELS["cloud"]]] == n_valid
    assert sum(n_valid) > 5 * exported.exported[0].n_points / len(exported.exported)


def test_a_rerun_recording_holds_the_same_frames_boxes_and_force(store: Path, tmp_path: Path) -> None:
    pytest.importorskip("rerun", reason="the 'rerun' extra (rerun-sdk) is not installed: --format rrd is "
                                        "not available")
    from rerun.chunk import RrdReader

    from workbench.viewer import ENTITIES, TIMELINE

    st = Store.open(store)
    run_id = st.run_ids()[0]
    res = export_runs(store, ExportSetup(runs=(run_id,), out=tmp_path, fmt="rrd"))
    assert res.layout is None
    [item] = res.exported
    assert item.path.suffix == ".rrd"
    [rec] = RrdReader(item.path).recordings()
    assert rec.recording_id == run_id
    rows: dict[str, list[tuple[int, dict[str, Any]]]] = defaultdict(list)
    for chunk in RrdReader(item.path).stream():
        batch = chunk.to_record_batch()
        if TIMELINE not in batch.schema.names:
            continue
        stamps = batch.column(TIMELINE).cast("int64").to_pylist()
        data = {n: batch.column(n).to_pylist() for n in batch.schema.names if ":" in n}
        for i, t in enumerate(stamps):
            rows[chunk.entity_path.lstrip("/")].append((t, {n: v[i] for n, v in data.items()}))
    for v in rows.values():
        v.sort(key=lambda x: x[0])
    stamps = [int(f["stamp_ns"]) for f in _frames(store, run_id)]
    assert [t for t, _ in rows[ENTITIES["cloud"]]] == stamps
    sizes = Counter(st.table("clouds", [run_id]).column("stamp_ns").to_pylist())
    assert [len(r["Points3D:positions"]) for _, r in rows[ENTITIES["cloud"]]] == [sizes[t] for t in stamps]
    assert [t for t, _ in rows[ENTITIES["obstacles"]]] == stamps
    obstacles = defaultdict(list)
    for r in st.table("obstacles", [run_id]).to_pylist():
        obstacles[r["stamp_ns"]].append(r)
    for t, r in rows[ENTITIES["obstacles"]]:
        want = sorted(obstacles.get(t, []), key=lambda o: o["obstacle"])
        assert np.asarray(r["Boxes3D:centers"] or np.zeros((0, 3))).reshape(-1, 3) == pytest.approx(
            np.array([[o["cx"], o["cy"], o["cz"]] for o in want]).reshape(-1, 3), abs=1e-6)
        assert (2 * np.asarray(r["Boxes3D:half_sizes"] or np.zeros((0, 3))).reshape(-1, 3)) == pytest.approx(
            np.array([[o["dx"], o["dy"], o["dz"]] for o in want]).reshape(-1, 3), abs=1e-6)
        assert [lbl.split("\n")[0].endswith(f"VPP {o['vpp_class']}") for lbl, o in
                zip(r["Boxes3D:labels"] or [], want, strict=True)] == [True] * len(want)
    wrench = sorted(st.table("wrench", [run_id]).to_pylist(), key=lambda w: w["stamp_ns"])
    fx = rows[f"{ENTITIES['force']}/fx"]
    assert [t for t, _ in fx] == [w["stamp_ns"] for w in wrench]
    assert [r["Scalars:scalars"][0] for _, r in fx[::101]] == [w["fx"] for w in wrench[::101]]
    assert len(rows[f"{ENTITIES['force']}/f_abs"]) == len(wrench)
    n_push = st.table("push_events", [run_id]).num_rows
    assert len(rows[ENTITIES["events"]]) == 3 * n_push
    tf = st.table("tf", [run_id]).to_pylist()
    want: dict[str, list[float]] = defaultdict(list)
    for r in tf:
        want[f"{ENTITIES['tf']}/{r['parent_frame']}/{r['child_frame']}"].append(r["tx"])
    logged = {e: [r["Transform3D:translation"][0][0] for _, r in v] for e, v in rows.items()
              if e.startswith(f"{ENTITIES['tf']}/")}
    assert set(logged) == set(want)
    for e, xs in want.items():
        assert sorted(logged[e]) == pytest.approx(sorted(xs), abs=1e-6)
