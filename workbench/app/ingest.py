"""The ingest use case: bag files -> decoded records -> store tables, one atomic run per input.

Only this module knows that ingest means io -> decode -> store. Each input is hashed (the run id),
read once in log-time order, decoded for the selected topics, and streamed into a run writer that
commits atomically; damaged inputs are read as far as possible and flagged.
"""

from __future__ import annotations

import dataclasses
import time
from collections import Counter, defaultdict
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, ThreadPoolExecutor
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from workbench import __version__
from workbench.app.config import IngestConfig
from workbench.app.perception import FeatureSink, PerceptionConfig, compute_features
from workbench.app.provenance import input_files, package_versions
from workbench.app.push import compute_push_events
from workbench.core import BagError, DecodeError, UsageError, WorkbenchError, config_to_dict
from workbench.decode import (
    WRENCH_STAMPED,
    MessageTypes,
    PointCloud,
    decode_pointcloud2,
    decode_pose,
    decode_tf,
    decode_wrench,
    decode_wrench_batch,
    resolve_stamp,
    xyz_bounds,
)
from workbench.features import PushConfig, voxel_downsample
from workbench.io import Connection, Health, RawMessage, find_bags, open_bag
from workbench.store import InputKey, RunWriter, Store

__all__ = ["IngestResult", "ingest", "ingest_one", "select_connections"]

Kind = Literal["cloud", "wrench", "tf", "tf_static", "pose"]

KIND_BY_MSGTYPE: dict[str, Kind] = {
    "sensor_msgs/msg/PointCloud2": "cloud",
    "geometry_msgs/msg/WrenchStamped": "wrench",
    "tf2_msgs/msg/TFMessage": "tf",
    "tf/msg/tfMessage": "tf",
    "geometry_msgs/msg/PoseStamped": "pose",
}
"""Message types that ingest decodes, and what each becomes."""

PRIMARY_KINDS = frozenset({"cloud", "wrench"})

Status = Literal["ingested", "exists", "damaged", "failed"]


@dataclass(frozen=True)
class IngestResult:
    """Outcome for one input: one status line in the CLI."""

    path: Path
    status: Status
    run_id: str | None = None
    message: str = ""
    n_frames: int = 0
    n_wrench: int = 0
    n_read: int = 0
    n_announced: int | None = None
    warnings: tuple[str, ...] = ()
    seconds: float = 0.0
    n_obstacles: int | None = None
    features_s: float = 0.0
    n_pushes: int | None = None


def select_connections(connections: Sequence[Connection], config: IngestConfig) -> dict[int, Kind]:
    """Connection id -> decoded kind, for the topics the config selects.

    With no topics configured: every PointCloud2 and WrenchStamped topic, plus tf and PoseStamped
    topics (later stages need them). Named topics are taken whatever their type is among the decoded
    ones; a named topic of another type is an error.
    """
    chosen: dict[int, Kind] = {}
    wanted = set(config.topics)
    for con in connections:
        kind = KIND_BY_MSGTYPE.get(con.msgtype)
        if kind == "tf" and con.topic.rstrip("/").endswith("tf_static"):
            kind = "tf_static"
        if wanted:
            if con.topic not in wanted:
                continue
            if kind is None:
                msg = (f"topic {con.topic!r} has type {con.msgtype}, which ingest cannot decode "
                       f"(decoded types: {', '.join(sorted(KIND_BY_MSGTYPE))})")
                raise UsageError(msg)
        if kind is not None:
            chosen[con.id] = kind
    return chosen


@dataclass
class _TopicStats:
    msgtype: str
    n_read: int = 0
    n_announced: int | None = None
    sources: set[str] = field(default_factory=set)


class _AlreadyStored(Exception):  # noqa: N818 - control flow inside this module only
    """The input's run was committed meanwhile (another process, or a copy under another name)."""


class _LazyRun:
    """The run writer, opened on first use so that hashing the input overlaps with decoding it.

    The run id (a content hash) is computed in a background thread; the writer, and with it the
    run's lock and staging folder, is only needed at the first flush of a batch.
    """

    def __init__(self, store: Store, run_id: Future[str], force: bool, stack: ExitStack) -> None:
        self.store = store
        self.future = run_id
        self.force = force
        self.stack = stack
        self._writer: RunWriter | None = None
        self._features: RunWriter | None = None

    @property
    def run_id(self) -> str:
        return self.future.result()

    @property
    def ready(self) -> bool:
        """Whether :meth:`writer` returns without waiting for the content hash."""
        return self._writer is not None or self.future.done()

    def writer(self) -> RunWriter:
        if self._writer is None:
            writer = self.stack.enter_context(self.store.begin_run(self.run_id, force=self.force))
            if writer.already_committed and not self.force:
                raise _AlreadyStored(self.run_id)
            self._writer = writer
        return self._writer

    def features_writer(self, key: str) -> RunWriter:
        """The writer of this run's features under config ``key`` (replaces stale ones)."""
        if self._features is None:
            self.writer()
            self._features = self.stack.enter_context(
                self.store.begin_run(self.run_id, scope_key=key, force=True))
        return self._features


class _RunSink:
    """Accumulates decoded records in column batches and streams them to the run writer."""

    def __init__(self, run: _LazyRun, config: IngestConfig, features: FeatureSink | None,
                 types: MessageTypes) -> None:
        self.run = run
        self.types = types
        self.wrench_raw: list[tuple[Connection, int, bytes]] = []
        self.topic_sources: dict[str, set[str]] = defaultdict(set)
        self.config = config
        self.features = features
        self.frame_rows: dict[str, list[Any]] = defaultdict(list)
        self.cloud_parts: list[tuple[str, int, int, np.ndarray]] = []
        self.cloud_points = 0
        self.wrench_rows: dict[str, list[Any]] = defaultdict(list)
        self.tf_rows: dict[str, list[Any]] = defaultdict(list)
        self.pose_rows: dict[str, list[Any]] = defaultdict(list)
        self.n_frames = 0
        self.n_wrench = 0

    def stamp(self, topic: str, header_ns: int, log_ns: int) -> tuple[int, str]:
        choice = self.config.time_sources.get(topic, self.config.time_source)
        if choice == "header":
            return header_ns, "header"
        if choice == "log":
            return log_ns, "log"
        return resolve_stamp(header_ns, log_ns)

    def add_cloud(self, msg: RawMessage, cloud: PointCloud) -> str:
        topic = msg.connection.topic
        stamp_ns, source = self.stamp(topic, cloud.header_stamp_ns, msg.log_time_ns)
        rows = self.frame_rows
        rows["frame_index"].append(self.n_frames)
        rows["stamp_ns"].append(stamp_ns)
        rows["log_time_ns"].append(msg.log_time_ns)
        rows["time_source"].append(source)
        rows["topic"].append(topic)
        rows["frame_id"].append(cloud.frame_id)
        rows["width"].append(cloud.width)
        rows["height"].append(cloud.height)
        rows["n_points"].append(cloud.n_points)
        rows["n_valid"].append(cloud.n_valid)
        xyz = cloud.xyz
        if xyz.shape[0]:
            lo, hi = cloud.bounds_m if cloud.bounds_m is not None else xyz_bounds(xyz)
            bounds: list[float | None] = [float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]),
                                          float(lo[2]), float(hi[2])]
            # The viewing copy must stay cheap: thin to the cap first, then merge points per voxel.
            sample = xyz
            if sample.shape[0] > self.config.view_max_points:
                sample = sample[:: -(-sample.shape[0] // self.config.view_max_points)]
            view = (voxel_downsample(sample, self.config.view_voxel_m).centroids.astype(np.float32)
                    if self.config.view_voxel_m > 0 else sample.copy())
            self.cloud_parts.append((topic, self.n_frames, stamp_ns, view))
            self.cloud_points += view.shape[0]
        else:
            bounds = [None] * 6
        for name, value in zip(("x_min", "x_max", "y_min", "y_max", "z_min", "z_max"), bounds,
                               strict=True):
            rows[name].append(value)
        if self.features is not None:
            self.features.add_cloud(self.n_frames, stamp_ns, topic, cloud)
        self.n_frames += 1
        if len(rows["stamp_ns"]) >= self.config.batch_rows // 4:
            self.flush_frames()
        # The viewing copy goes to the store about a row group at a time, written there on the other
        # core while reading goes on, once the run id is known; until then it is buffered up to
        # 100 * batch_rows points.
        if self.cloud_points >= self.config.batch_rows * 100 or (
                self.cloud_points >= _CLOUD_FLUSH_POINTS and self.run.ready):
            self.flush_clouds()
        return source

    def add_wrench(self, msg: RawMessage, topic: str, header_ns: int, frame_id: str,
                   force: tuple[float, float, float], torque: tuple[float, float, float],
                   count: bool = True) -> str:
        stamp_ns, source = self.stamp(topic, header_ns, msg.log_time_ns)
        rows = self.wrench_rows
        rows["stamp_ns"].append(stamp_ns)
        rows["log_time_ns"].append(msg.log_time_ns)
        rows["topic"].append(topic)
        rows["frame_id"].append(frame_id)
        for name, value in zip(("fx", "fy", "fz", "tx", "ty", "tz"), (*force, *torque), strict=True):
            rows[name].append(value)
        if count:
            self.n_wrench += 1
        if len(rows["stamp_ns"]) >= self.config.batch_rows:
            self._flush("wrench", self.wrench_rows)
        return source

    def add_wrench_raw(self, msg: RawMessage) -> str:
        """Buffer a standard-layout WrenchStamped payload; decoded in bulk at the next flush.

        Returns '' (the time source is known only after the bulk decode)."""
        self.wrench_raw.append((msg.connection, msg.log_time_ns, bytes(msg.data)))
        self.n_wrench += 1
        if len(self.wrench_raw) >= self.config.batch_rows:
            self.flush_wrench()
        return ""

    def _decode_raw_wrenches(self, types: MessageTypes) -> None:
        groups: dict[int, list[tuple[Connection, int, bytes]]] = defaultdict(list)
        for item in self.wrench_raw:
            groups[item[0].id].append(item)
        self.wrench_raw.clear()
        for items in groups.values():
            con = items[0][0]
            batch = decode_wrench_batch([p for _, _, p in items], con.encoding)
            if batch is None:  # unusual bytes: one by one, with the generic fallback
                for c, log_ns, payload in items:
                    w = decode_wrench(RawMessage(c, log_ns, payload), types)
                    source = self.add_wrench(RawMessage(c, log_ns, payload), c.topic, w.header_stamp_ns,
                                             w.frame_id, w.force_n, w.torque_nm, count=False)
                    self.topic_sources[c.topic].add(source)
                continue
            logs = np.fromiter((t for _, t, _ in items), np.int64, len(items))
            header_ns = batch.header_stamp_ns
            choice = self.config.time_sources.get(con.topic, self.config.time_source)
            use_log = np.zeros(len(items), bool) if choice == "header" else (
                np.ones(len(items), bool) if choice == "log" else header_ns <= 0)
            self.topic_sources[con.topic].update(
                {"log"} if use_log.all() else ({"header"} if not use_log.any() else {"header", "log"}))
            v = batch.values
            self.run.writer().append("wrench", {
                "stamp_ns": np.where(use_log, logs, header_ns), "log_time_ns": logs, "topic": con.topic,
                "frame_id": batch.frame_id, "fx": v[:, 0], "fy": v[:, 1], "fz": v[:, 2], "tx": v[:, 3],
                "ty": v[:, 4], "tz": v[:, 5]})

    def _flush(self, table: str, rows: dict[str, list[Any]]) -> None:
        if not rows or not next(iter(rows.values())):
            return
        self.run.writer().append(table, dict(rows))
        rows.clear()

    def flush_frames(self) -> None:
        self._flush("frames", self.frame_rows)

    def flush_wrench(self) -> None:
        if self.wrench_raw:
            self._decode_raw_wrenches(self.types)
        self._flush("wrench", self.wrench_rows)

    def flush_clouds(self) -> None:
        if not self.cloud_parts:
            return
        sizes = [p[3].shape[0] for p in self.cloud_parts]
        xyz = np.concatenate([p[3] for p in self.cloud_parts])
        self.run.writer().append("clouds", {
            "topic": (self.cloud_parts[0][0] if len({p[0] for p in self.cloud_parts}) == 1
                      else np.repeat(np.array([p[0] for p in self.cloud_parts], dtype=object), sizes)),
            "frame_index": np.repeat(np.array([p[1] for p in self.cloud_parts], dtype=np.int32), sizes),
            "stamp_ns": np.repeat(np.array([p[2] for p in self.cloud_parts], dtype=np.int64), sizes),
            "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2],
        })
        self.cloud_parts.clear()
        self.cloud_points = 0

    def flush_all(self) -> None:
        self.flush_frames()
        self.flush_wrench()
        self.flush_clouds()
        self._flush("tf", self.tf_rows)
        self._flush("poses", self.pose_rows)


def ingest_one(path: Path, store_root: Path, config: IngestConfig, *, force: bool = False,
               perception: PerceptionConfig | None = None, push: PushConfig | None = None,
               frame_workers: int = 0, progress: Callable[[int], None] | None = None) -> IngestResult:
    """Ingest one bag input into the store at ``store_root``; never raises for bad input.

    Returns ``failed`` (nothing stored) when the input cannot be opened, ``damaged`` when only part
    of it could be read (what was read is stored, with the health record), ``exists`` when this
    exact content is already in the store (``force`` re-ingests it). With ``push`` the push events
    of the force stream are detected after the run is committed. With ``perception`` the
    features of every frame are computed in the same pass and committed after the run; a run stored
    without features for that config (an earlier ``--no-features`` ingest, or a crash between the two
    commits) gets them from :func:`workbench.app.perception.compute_features`.
    """
    t0 = time.perf_counter()
    try:
        store = Store.open(store_root, create=True)
        files = input_files(path)
        key = InputKey.of(path)
        cached = None if force else store.lookup_input(key)
        if cached is not None and store.has_run(cached):
            note = "already ingested (use --force to redo)"
            if perception is not None and not store.has_run(cached, scope_key=perception.key):
                [feat] = compute_features(store_root, perception, [cached])
                note += f"; features {feat.status}" + (f": {feat.message}" if feat.message else "")
            return IngestResult(path, "exists", cached, note, seconds=time.perf_counter() - t0)
        with open_bag(path) as reader, ExitStack() as stack:
            features = None
            if perception is not None:
                pkey = perception.key
                box: list[_LazyRun] = []
                features = FeatureSink(perception, lambda: box[0].features_writer(pkey), reader.health,
                                       workers=frame_workers)
                stack.callback(features.close)
            hasher = stack.enter_context(ThreadPoolExecutor(max_workers=1))
            run_id: Future[str] = hasher.submit(files.content_hash)
            result = _ingest_reader(reader, path, store, run_id, files.size_bytes, config, force,
                                    features, box if features is not None else [], progress, t0)
            store.remember_input(key, run_id.result())
        if push is not None and result.status in ("ingested", "damaged") and result.n_wrench:
            [pushes] = compute_push_events(store_root, push, [run_id.result()], force=True)
            result = dataclasses.replace(result, n_pushes=pushes.n_events,
                                         warnings=result.warnings + pushes.warnings)
        return result
    except BagError as err:
        return IngestResult(path, "failed", None, str(err), seconds=time.perf_counter() - t0)
    except OSError as err:
        return IngestResult(path, "failed", None, f"{path}: {err.strerror or err}",
                            seconds=time.perf_counter() - t0)


def _ingest_reader(reader: Any, path: Path, store: Store, run_id_future: Future[str], size_bytes: int,
                   config: IngestConfig, force: bool, features: FeatureSink | None,
                   run_box: list[_LazyRun], progress: Callable[[int], None] | None,
                   t0: float) -> IngestResult:
    connections: tuple[Connection, ...] = reader.connections
    health: Health = reader.health
    types = MessageTypes(connections)
    kinds = select_connections(connections, config)
    for con_id, reason in types.undecodable.items():
        con = next(c for c in connections if c.id == con_id)
        if con_id in kinds:
            health.warn(f"topic {con.topic} ({con.msgtype}): cannot decode, skipped: {reason}")
            del kinds[con_id]
    if not any(k in PRIMARY_KINDS for k in kinds.values()):
        health.warn("no PointCloud2 or WrenchStamped topic selected in this input")

    stats: dict[str, _TopicStats] = {}
    for con in connections:
        st = stats.setdefault(con.topic, _TopicStats(con.msgtype))
        if con.n_announced is not None:
            st.n_announced = (st.n_announced or 0) + con.n_announced

    with ExitStack() as stack:
        run = _LazyRun(store, run_id_future, force, stack)
        run_box.append(run)
        try:
            return _read_into(reader, run, path, stats, kinds, types, health, size_bytes, config,
                              features, progress, t0)
        except _AlreadyStored:
            return IngestResult(path, "exists", run.run_id, "already ingested (same content)",
                                seconds=time.perf_counter() - t0)


def _read_into(reader: Any, run: _LazyRun, path: Path, stats: dict[str, _TopicStats],
               kinds: dict[int, Kind], types: MessageTypes, health: Health, size_bytes: int,
               config: IngestConfig, features: FeatureSink | None,
               progress: Callable[[int], None] | None, t0: float) -> IngestResult:
    connections: tuple[Connection, ...] = reader.connections
    decode_failures: Counter[str] = Counter()
    sink = _RunSink(run, config, features, types)
    n_read = 0
    first_ns = _NO_TIME
    last_ns = -_NO_TIME
    # One handler per connection, chosen once: the hot loop only counts and dispatches.
    handlers = {con.id: _handler(sink, types, kind, con) for con in connections
                if (kind := kinds.get(con.id)) is not None}
    topic_stats = {con.id: stats[con.topic] for con in connections}
    for msg in reader.messages():
        n_read += 1
        con = msg.connection
        st = topic_stats[con.id]
        st.n_read += 1
        log_ns = msg.log_time_ns
        if log_ns < first_ns:  # noqa: PLR1730 - cheaper than a min() call, once per message
            first_ns = log_ns
        if log_ns > last_ns:  # noqa: PLR1730
            last_ns = log_ns
        handler = handlers.get(con.id)
        if handler is None:
            continue
        try:
            source = handler(msg)
        except DecodeError as err:
            decode_failures[f"{con.topic}: {err}"] += 1
            continue
        if source:
            st.sources.add(source)
        if progress is not None and n_read % 2048 == 0:
            progress(n_read)
    sink.flush_all()
    for topic, sources in sink.topic_sources.items():
        stats[topic].sources.update(sources)
    for text, count in decode_failures.items():
        health.warn(f"{count} message(s) not decoded on {text}")

    n_announced = _announced_total(reader, stats)
    if n_announced is not None and n_read < n_announced and not health.damaged:
        health.warn(f"read {n_read} of {n_announced} announced messages")
    summary = reader.summary
    seen = (first_ns, last_ns) if n_read else (None, None)
    start_ns = summary.start_ns if summary.start_ns is not None else seen[0]
    end_ns = summary.end_ns if summary.end_ns is not None else seen[1]
    if seen[0] is not None and (start_ns is None or seen[0] < start_ns):
        start_ns = seen[0]
    if seen[1] is not None and (end_ns is None or seen[1] > end_ns):
        end_ns = seen[1]
    status_health = "damaged" if health.damaged else ("warnings" if health.warnings else "ok")
    selected_topics = {c.topic for c in connections if c.id in kinds}
    topic_names = sorted(stats)
    run_id = run.run_id
    writer = run.writer()
    writer.append("topics", {
        "run_id": [run_id] * len(topic_names),
        "topic": topic_names,
        "msgtype": [stats[t].msgtype for t in topic_names],
        "n_messages": [stats[t].n_read for t in topic_names],
        "n_announced": [stats[t].n_announced for t in topic_names],
        "time_source": [_source_label(stats[t].sources) for t in topic_names],
        "selected": [t in selected_topics for t in topic_names],
        "decodable": [not any(c.topic == t and c.id in types.undecodable for c in connections)
                      for t in topic_names],
        "note": [None] * len(topic_names),
    })
    config_json = _json(config_to_dict(config))
    writer.append("runs", {
        "run_id": [run_id],
        "source_path": [str(path.resolve())],
        "format": [summary.format],
        "storage": [summary.storage],
        "compression": [summary.compression],
        "size_bytes": [size_bytes],
        "start_ns": [start_ns],
        "end_ns": [end_ns],
        "duration_s": [((end_ns - start_ns) / 1e9) if start_ns is not None and end_ns is not None
                       else 0.0],
        "n_messages_announced": [n_announced],
        "n_messages_read": [n_read],
        "n_frames": [sink.n_frames],
        "n_wrench": [sink.n_wrench],
        "health": [status_health],
        "warnings": [list(health.warnings)],
        "ingested_at_ns": [time.time_ns()],
        "workbench_version": [__version__],
        "config_json": [config_json],
        "features_config_hash": [None if features is None else features.key],
    })
    writer.set_provenance(source_path=str(path.resolve()), config=config_to_dict(config),
                          versions=package_versions())
    writer.commit()
    if features is not None:
        features.finish({"source_path": str(path.resolve())})
    status: Status = "damaged" if health.damaged else "ingested"
    return IngestResult(path, status, run_id, "; ".join(health.warnings), sink.n_frames, sink.n_wrench,
                        n_read, n_announced, tuple(health.warnings), time.perf_counter() - t0,
                        features.n_obstacles if features is not None else None,
                        features.seconds if features is not None else 0.0)


_CLOUD_FLUSH_POINTS = 250_000
"""Viewing-copy points handed to the store at once when its writer is open (near a row group)."""

_NO_TIME = 2**64
"""Start value of the earliest log time seen (larger than any uint64 time in a bag)."""

Handler = Callable[[RawMessage], str]
"""Decodes one message of a connection into the sink; returns the time source used ('' if none)."""


def _handler(sink: _RunSink, types: MessageTypes, kind: Kind, con: Connection) -> Handler:
    """The handler for messages of ``con`` decoded as ``kind``."""
    if kind == "wrench" and types.has_layout(con, WRENCH_STAMPED):
        return sink.add_wrench_raw
    if kind == "cloud":
        def cloud(msg: RawMessage) -> str:
            return sink.add_cloud(msg, decode_pointcloud2(msg, types, extra_fields=False))
        return cloud

    def other(msg: RawMessage) -> str:
        return _decode_into(sink, types, kind, msg)
    return other


def _decode_into(sink: _RunSink, types: MessageTypes, kind: Kind, msg: RawMessage) -> str:
    topic = msg.connection.topic
    if kind == "cloud":
        return sink.add_cloud(msg, decode_pointcloud2(msg, types, extra_fields=False))
    if kind == "wrench":
        if types.has_layout(msg.connection, WRENCH_STAMPED):
            return sink.add_wrench_raw(msg)
        w = decode_wrench(msg, types)
        return sink.add_wrench(msg, topic, w.header_stamp_ns, w.frame_id, w.force_n, w.torque_nm)
    if kind in ("tf", "tf_static"):
        rows = sink.tf_rows
        transforms = decode_tf(msg, types, static=kind == "tf_static")
        if sink.features is not None:
            sink.features.add_transforms(transforms)
        for t in transforms:
            rows["stamp_ns"].append(t.stamp_ns)
            rows["parent_frame"].append(t.parent_frame)
            rows["child_frame"].append(t.child_frame)
            rows["static"].append(t.static)
            for name, v in zip(("tx", "ty", "tz"), t.translation_m, strict=True):
                rows[name].append(v)
            for name, v in zip(("qx", "qy", "qz", "qw"), t.rotation_xyzw, strict=True):
                rows[name].append(v)
        return ""
    p = decode_pose(msg, types)
    stamp_ns, source = sink.stamp(topic, p.header_stamp_ns, msg.log_time_ns)
    rows = sink.pose_rows
    rows["topic"].append(topic)
    rows["stamp_ns"].append(stamp_ns)
    rows["frame_id"].append(p.frame_id)
    for name, v in zip(("px", "py", "pz"), p.position_m, strict=True):
        rows[name].append(v)
    for name, v in zip(("qx", "qy", "qz", "qw"), p.orientation_xyzw, strict=True):
        rows[name].append(v)
    return source


def _announced_total(reader: Any, stats: dict[str, _TopicStats]) -> int | None:
    if reader.summary.n_announced is not None:
        return int(reader.summary.n_announced)
    counts = [s.n_announced for s in stats.values()]
    if counts and all(c is not None for c in counts):
        return sum(c for c in counts if c is not None)
    return None


def _source_label(sources: set[str]) -> str | None:
    if not sources:
        return None
    return next(iter(sources)) if len(sources) == 1 else "mixed"


def _json(obj: object) -> str:
    import json

    return json.dumps(obj, sort_keys=True)


def check_topics(paths: Iterable[Path], topics: Sequence[str]) -> None:
    """Raise :class:`UsageError` when a requested topic is in none of the readable inputs."""
    if not topics:
        return
    seen: set[str] = set()
    for path in paths:
        try:
            with open_bag(path) as reader:
                seen.update(c.topic for c in reader.connections)
        except WorkbenchError:
            continue
    missing = [t for t in topics if t not in seen]
    if missing:
        available = ", ".join(sorted(seen)) or "none"
        msg = f"topic {missing[0]!r} is in none of the inputs (topics there: {available})"
        raise UsageError(msg)


def ingest(paths: Sequence[Path], store_root: Path, config: IngestConfig, *, force: bool = False,
           jobs: int = 1, perception: PerceptionConfig | None = None, push: PushConfig | None = None,
           on_result: Callable[[IngestResult], None] | None = None) -> list[IngestResult]:
    """Ingest every bag found under ``paths`` (files and folders, searched recursively).

    Inputs are processed in ``jobs`` worker processes; results come back in input order and are
    also passed to ``on_result`` as each finishes. ``perception`` computes the features of every
    frame with that config (``None``: decoded data only; ``workbench features`` can add them later);
    ``push`` detects the push events of each run's force stream (``workbench push-events`` later).
    """
    bags = find_bags(list(paths))
    check_topics(bags, config.topics)
    Store.open(store_root, create=True)
    results: list[IngestResult] = []
    if jobs <= 1 or len(bags) <= 1:
        for bag in bags:
            res = ingest_one(bag, store_root, config, force=force, perception=perception, push=push,
                             frame_workers=jobs if jobs > 1 else 0)
            results.append(res)
            if on_result is not None:
                on_result(res)
        return results
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(ingest_one, bag, store_root, config, force=force, perception=perception,
                               push=push) for bag in bags]
        for fut in futures:
            res = fut.result()
            results.append(res)
            if on_result is not None:
                on_result(res)
    return results
