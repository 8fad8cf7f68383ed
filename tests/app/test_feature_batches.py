"""A run's features computed by frame batches (tasks side by side) are the features one task computes.

Each batch reads only the chunks of the bag that hold its frames and takes the run's stored
transforms up to each frame (``tf.frames_before``); the coordinator merges the batches' parts in
frame order. The bags are simulated pushes written by the real writers (21 frames, about 12 MB in
11 chunks); ``frames_per_task`` is made small instead of the run long. One bag has a camera whose
transform changes with every frame and is published just after each cloud, so a frame perceived
with the transforms of later frames (or without those of earlier ones) gets other obstacle values.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pytest
from heard import Heard
from storesnap import differences, snapshot

from workbench.app.config import IngestConfig
from workbench.app.frames import FrameSource
from workbench.app.ingest import ingest
from workbench.app.perception import FeatureRunResult, PerceptionConfig, StoredTransforms, compute_features
from workbench.core.progress import listening
from workbench.decode import Transform
from workbench.features import PushConfig
from workbench.io import Health
from workbench.sim import SimConfig, simulate_experiment
from workbench.sim.bagwriter import write_experiment
from workbench.store import Store

CAMERA = "camera_optical_frame"
PERCEPTION = PerceptionConfig()


def _moving_camera(bag: Path, out: Path) -> Path:
    """``bag`` (rosbag2 MCAP) with its static base_link -> camera transform replaced by a dynamic one
    that tilts by up to 0.1 rad from frame to frame, published 1 ms after each cloud with a stamp 30 ms
    ahead of it: a frame's matrix is then the last published sample, which a lookup that already
    knew the next sample would interpolate away."""
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    tf_msg = ts.types["tf2_msgs/msg/TFMessage"]
    stamped = ts.types["geometry_msgs/msg/TransformStamped"]
    rng = np.random.default_rng(3)
    with Reader(bag) as reader, Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns: dict[str, Any] = {}
        static: Any = None
        items: list[tuple[int, str, str, Any]] = []
        for con, log_ns, raw in reader.messages():
            msg = ts.deserialize_cdr(raw, con.msgtype)
            if con.topic == "/tf_static":
                static = next(t for t in msg.transforms if t.child_frame_id == CAMERA)
                rest = [t for t in msg.transforms if t.child_frame_id != CAMERA]
                if not rest:
                    continue
                msg = tf_msg(transforms=rest)
            items.append((log_ns, con.topic, con.msgtype, msg))
            if con.msgtype == "sensor_msgs/msg/PointCloud2":
                assert static is not None
                pitch = float(rng.uniform(-0.1, 0.1))
                q = static.transform.rotation
                dq = (0.0, np.sin(pitch / 2), 0.0, np.cos(pitch / 2))  # about the camera's y axis
                x, y, z, w = q.x, q.y, q.z, q.w
                rot = ts.types["geometry_msgs/msg/Quaternion"](
                    x=w * dq[0] + x * dq[3] + y * dq[2] - z * dq[1],
                    y=w * dq[1] - x * dq[2] + y * dq[3] + z * dq[0],
                    z=w * dq[2] + x * dq[1] - y * dq[0] + z * dq[3],
                    w=w * dq[3] - x * dq[0] - y * dq[1] - z * dq[2])
                stamp_ns = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec + 30_000_000
                header = ts.types["std_msgs/msg/Header"](
                    stamp=ts.types["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9,
                                                                  nanosec=stamp_ns % 10**9),
                    frame_id=static.header.frame_id)
                moving = stamped(header=header, child_frame_id=CAMERA,
                                 transform=ts.types["geometry_msgs/msg/Transform"](
                                     translation=static.transform.translation, rotation=rot))
                moved = tf_msg(transforms=[moving])
                items.append((log_ns + 1_000_000, "/tf", "tf2_msgs/msg/TFMessage", moved))
        items.sort(key=lambda i: i[0])
        for log_ns, topic, msgtype, msg in items:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conns[topic], log_ns, ts.serialize_cdr(msg, msgtype))
    return out


def _cloud_twice(bag: Path, out: Path, which: int = 10) -> Path:
    """``bag`` (rosbag2 MCAP) with its cloud number ``which`` written twice at the same log time, the
    second copy's points moved 0.3 m up: two frames of one topic and log time that differ."""
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    with Reader(bag) as reader, Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns: dict[str, Any] = {}
        n_clouds = 0
        for con, log_ns, raw in reader.messages():
            if con.topic not in conns:
                conns[con.topic] = writer.add_connection(con.topic, con.msgtype, typestore=ts)
            writer.write(conns[con.topic], log_ns, raw)
            if con.msgtype == "sensor_msgs/msg/PointCloud2":
                if n_clouds == which:
                    msg = ts.deserialize_cdr(raw, con.msgtype)
                    xyz = np.frombuffer(bytes(msg.data), dtype=np.float32).copy()
                    xyz = xyz.reshape(-1, msg.point_step // 4)
                    xyz[:, 1] -= 0.3  # optical frame: y is down
                    msg.data = xyz.view(np.uint8).reshape(-1)
                    writer.write(conns[con.topic], log_ns, ts.serialize_cdr(msg, con.msgtype))
                n_clouds += 1
    return out


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("bags")
    result = simulate_experiment(SimConfig(), 3, 4)  # rock4 pushed uphill: it moves
    written = {fmt: write_experiment(result, out / fmt, fmt) for fmt in ("ros1", "ros2-mcap", "mcap")}
    written["moving-camera"] = _moving_camera(written["ros2-mcap"], out / "moving")
    written["cloud-twice"] = _cloud_twice(written["ros2-mcap"], out / "twice")
    return written


def _decoded(bag: Path, root: Path) -> str:
    [result] = ingest([bag], root, IngestConfig(), perception=None, push=None)
    assert result.status == "ingested"
    assert result.run_id is not None
    return result.run_id


def _features(root: Path, **kwargs: Any) -> tuple[FeatureRunResult, list[str]]:
    heard = Heard()
    with listening(heard):
        [result] = compute_features(root, PERCEPTION, **kwargs)
    return result, heard.items


def _feature_tables(root: Path) -> dict[str, pa.Table]:
    store = Store.open(root)
    [run_id] = store.run_ids()
    provenance = store.manifest(run_id, PERCEPTION.key)["provenance"]
    assert not any((root / "staging").iterdir())  # no part left behind
    return {"obstacles": store.table("obstacles", scope_key=PERCEPTION.key),
            "target_points": store.table("target_points", scope_key=PERCEPTION.key),
            "provenance": pa.table({"json": [str(sorted(provenance.items()))]})}  # type: ignore[union-attr]


@pytest.mark.parametrize("fmt", ["ros1", "ros2-mcap", "mcap", "moving-camera"])
def test_features_by_frame_batches_are_the_features_of_one_task(bags: dict[str, Path], tmp_path: Path,
                                                                fmt: str) -> None:
    _decoded(bags[fmt], tmp_path / "one")
    _decoded(bags[fmt], tmp_path / "batches")
    one, items_one = _features(tmp_path / "one")
    split, items = _features(tmp_path / "batches", jobs=2, frames_per_task=5)
    assert not any(" frames " in i for i in items_one)
    batches = [i for i in items if " frames " in i]
    assert len(batches) == 5, items  # 21 frames in batches of at most 5: one task per batch
    assert (one.status, one.n_frames, one.n_obstacles, one.message) == (
        split.status, split.n_frames, split.n_obstacles, split.message)
    assert one.status == "computed"
    assert one.n_frames == 21
    assert one.n_obstacles
    a, b = _feature_tables(tmp_path / "one"), _feature_tables(tmp_path / "batches")
    assert a["target_points"].num_rows > 1000
    for name in a:
        assert a[name].equals(b[name]), name


def test_recomputed_features_are_those_ingest_computed_while_reading(bags: dict[str, Path],
                                                                     tmp_path: Path) -> None:
    """Ingest perceives each frame with the transforms read before it; recomputing (one task or
    batches) gives each frame the same ones from the store, not the bag's whole tf."""
    bag = bags["moving-camera"]
    [read] = ingest([bag], tmp_path / "read", IngestConfig(), perception=PERCEPTION, push=None)
    assert read.status == "ingested"
    tf = Store.open(tmp_path / "read").table("tf")
    before, child = tf.column("frames_before").to_pylist(), tf.column("child_frame").to_pylist()
    camera = [b for b, c in zip(before, child, strict=True) if c == CAMERA]
    assert camera == list(range(1, 22))  # each published just after its frame
    _decoded(bag, tmp_path / "later")
    _features(tmp_path / "later", jobs=2, frames_per_task=5)
    a, b = _feature_tables(tmp_path / "read"), _feature_tables(tmp_path / "later")
    assert a["obstacles"].equals(b["obstacles"])
    assert a["target_points"].equals(b["target_points"])
    assert "no tf from camera_optical_frame" in str(a["provenance"].column("json")[0])  # frame 0's
    assert a["provenance"].equals(b["provenance"])  # the same warnings, those of frame 0 included


def test_two_frames_of_one_topic_and_log_time_are_each_perceived_as_itself(bags: dict[str, Path],
                                                                          tmp_path: Path) -> None:
    """Ingest perceives both messages; recomputing tells them apart by order (one task, and batches of
    two frames, which may not cut between them)."""
    bag = bags["cloud-twice"]
    [read] = ingest([bag], tmp_path / "read", IngestConfig(), perception=PERCEPTION, push=None)
    assert read.n_frames == 22
    obstacles = _feature_tables(tmp_path / "read")["obstacles"]
    by_frame = {i: obstacles.column("frame_index").to_pylist().count(i) for i in (10, 11)}
    assert by_frame[10] >= 1
    assert by_frame[11] >= 1
    for name, kwargs in (("one", {}), ("batches", {"jobs": 2, "frames_per_task": 2})):
        _decoded(bag, tmp_path / name)
        result, items = _features(tmp_path / name, **kwargs)
        assert result.n_frames == 22, name
        assert (" frames " in " ".join(items)) == (name == "batches")
        got = _feature_tables(tmp_path / name)
        assert got["obstacles"].equals(obstacles), name


def test_batches_are_about_equal_and_never_cut_between_frames_logged_at_one_time() -> None:
    from workbench.app.perception import _batch_bounds

    assert _batch_bounds(list(range(21)), 5) == [0, 4, 8, 12, 16, 21]
    assert _batch_bounds(list(range(10)), 10) == [0, 10]
    assert _batch_bounds([0, 1, 2, 2, 2, 3, 4, 5], 2) == [0, 2, 5, 6, 8]
    assert _batch_bounds([7] * 6, 2) == [0, 6]


def test_the_moving_camera_bag_tells_a_frame_given_later_transforms_apart(
        bags: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The check above can fail: given every transform of the run at once, the frames' obstacles differ."""
    _decoded(bags["moving-camera"], tmp_path / "right")
    _decoded(bags["moving-camera"], tmp_path / "wrong")
    _features(tmp_path / "right")
    def everything(self: StoredTransforms, frame_index: int, source: FrameSource) -> None:
        del frame_index
        self.rest(source)

    monkeypatch.setattr(StoredTransforms, "until", everything)
    _features(tmp_path / "wrong")
    right, wrong = _feature_tables(tmp_path / "right"), _feature_tables(tmp_path / "wrong")
    assert right["obstacles"].num_rows
    assert not right["obstacles"].equals(wrong["obstacles"])


def test_stored_transforms_reach_a_frame_source_frame_by_frame() -> None:
    health = Health()
    source = FrameSource(PERCEPTION.frames, health)
    t = [Transform(stamp_ns=i, parent_frame="base_link", child_frame="cam",
                   translation_m=(float(i), 0.0, 0.0), rotation_xyzw=(0.0, 0.0, 0.0, 1.0), static=False)
         for i in range(4)]
    stored = StoredTransforms.from_transforms([(0, t[0]), (0, t[1]), (2, t[2]), (5, t[3])])
    stored.until(0, source)
    assert source.tf.lookup("base_link", "cam", 10)[0, 3] == 1.0  # the last of the two it has
    stored.until(1, source)
    assert source.tf.lookup("base_link", "cam", 10)[0, 3] == 1.0  # none read before frame 1
    stored.until(4, source)
    assert source.tf.lookup("base_link", "cam", 10)[0, 3] == 2.0
    stored.until(5, source)
    assert source.tf.lookup("base_link", "cam", 10)[0, 3] == 3.0


def test_runs_stored_before_tf_version_2_are_one_task_with_the_bags_tf(bags: dict[str, Path],
                                                                       tmp_path: Path) -> None:
    """A run whose tf table lacks ``frames_before`` (stored by an older workbench) reads as nulls there;
    its features are then computed in one task, from the bag's tf as before."""
    import json

    import pyarrow.parquet as pq

    root = tmp_path / "old"
    run_id = _decoded(bags["ros2-mcap"], root)
    unit = root / "runs" / run_id
    tf_file = unit / "tf.parquet"
    pq.write_table(pq.read_table(tf_file).drop_columns(["frames_before"]), tf_file)
    manifest = json.loads((unit / "manifest.json").read_text())
    manifest["tables"]["tf"]["table_version"] = 1
    (unit / "manifest.json").write_text(json.dumps(manifest))
    store = Store.open(root)
    tf = store.table("tf", [run_id])
    assert tf.num_rows
    assert tf.column("frames_before").null_count == tf.num_rows
    assert store.query("SELECT count(*) AS n, count(frames_before) AS known FROM tf").to_pylist() == [
        {"n": tf.num_rows, "known": 0}]
    old, items = _features(root, jobs=2, frames_per_task=5)
    assert not any(" frames " in i for i in items)
    _decoded(bags["ros2-mcap"], tmp_path / "new")
    new, _ = _features(tmp_path / "new", jobs=2, frames_per_task=5)
    assert (old.status, old.n_obstacles) == (new.status, new.n_obstacles) == ("computed", new.n_obstacles)
    assert _feature_tables(root)["obstacles"].equals(_feature_tables(tmp_path / "new")["obstacles"])


def test_a_failed_batch_fails_the_runs_features_and_stores_none(bags: dict[str, Path], tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    from workbench.app import perception

    _decoded(bags["ros1"], tmp_path / "store")
    real = perception._perceive_frames

    def broken(reader: Any, sink: Any, frames: Any, stored: Any, chunk_range: Any = None, **kw: Any) -> None:
        if frames and frames[0]["frame_index"] > 10:
            from workbench.core import DecodeError

            raise DecodeError("frame 11: cannot decode (as a corrupt chunk would)")
        real(reader, sink, frames, stored, chunk_range, **kw)

    monkeypatch.setattr(perception, "_perceive_frames", broken)
    monkeypatch.setattr(perception, "run_each", _in_process(perception.run_each))
    result, items = _features(tmp_path / "store", jobs=2, frames_per_task=5)
    assert result.status == "failed"
    assert "frame 11: cannot decode" in result.message
    assert sum(" frames " in i and i.endswith(" failed") for i in items) >= 1
    store = Store.open(tmp_path / "store")
    [run_id] = store.run_ids()
    assert not store.has_run(run_id, scope_key=PERCEPTION.key)
    assert not any((tmp_path / "store" / "staging").iterdir())


def _in_process(run_each: Any) -> Any:
    """``run_each`` with its items run here (so that a monkeypatched function is the one they call)."""
    def here(items: Any, work: Any, **kwargs: Any) -> Any:
        return run_each(items, work, **{**kwargs, "jobs": 1})
    return here


def test_a_split_ingest_computes_features_by_batches_and_stores_what_a_whole_ingest_stores(
        bags: dict[str, Path], tmp_path: Path) -> None:
    bag = bags["moving-camera"]
    [whole] = ingest([bag], tmp_path / "whole", IngestConfig(), perception=PERCEPTION, push=PushConfig())
    heard = Heard()
    with listening(heard):
        [split] = ingest([bag], tmp_path / "split", IngestConfig(split_bytes=3 << 20, frames_per_task=5),
                         jobs=2, perception=PERCEPTION, push=PushConfig())
    assert sum(" part " in i for i in heard.items) >= 2
    assert sum(" frames " in i for i in heard.items) == 5
    assert (whole.status, whole.n_frames, whole.n_obstacles, whole.n_pushes) == (
        split.status, split.n_frames, split.n_obstacles, split.n_pushes)
    assert whole.n_obstacles
    assert whole.n_pushes
    assert differences(snapshot(tmp_path / "whole"), snapshot(tmp_path / "split")) == []
