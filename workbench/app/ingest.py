"""The ingest use case: bag files -> decoded records -> store tables, one atomic run per input.

Only this module knows that ingest means io -> decode -> store. Each input is hashed (the run id),
read once in log-time order, decoded for the selected topics, and streamed into a run writer that
commits atomically; damaged inputs are read as far as possible and flagged.
"""

from __future__ import annotations

import ctypes
import dataclasses
import math
import os
import signal
import sys
import threading
import time
from collections import Counter, defaultdict
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, ThreadPoolExecutor
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from workbench import __version__
from workbench.app.config import IngestConfig
from workbench.app.perception import FeatureSink, PerceptionConfig, compute_features
from workbench.app.provenance import input_files, package_versions
from workbench.app.push import compute_push_events
from workbench.core import BagError, DecodeError, UsageError, WorkbenchError, config_hash, config_to_dict
from workbench.decode import (
    WRENCH_STAMPED,
    MessageTypes,
    PointCloud,
    decode_pointcloud2,
    decode_pose,
    decode_tf,
    decode_wrench,
    implausible_wrench,
    resolve_stamp,
    split_wrench_batch,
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


class _Faults:
    """Messages skipped while decoding, per topic and reason: counted, with their first log times.

    Each (topic, reason) becomes one health line at the end of the input, and makes the run
    damaged: what was stored is less than what the bag holds.
    """

    SHOWN = 3
    """Log times named per health line."""

    def __init__(self) -> None:
        self.counts: Counter[tuple[str, str]] = Counter()
        self.stamps: dict[tuple[str, str], list[int]] = {}
        self.examples: dict[tuple[str, str], str] = {}

    def skip(self, topic: str, reason: str, log_ns: int, example: str) -> None:
        key = (topic, reason)
        self.counts[key] += 1
        shown = self.stamps.setdefault(key, [])
        if len(shown) < self.SHOWN:
            shown.append(log_ns)
        self.examples.setdefault(key, example)

    def report(self, health: Health, n_read: dict[str, int]) -> None:
        for (topic, reason), count in self.counts.items():
            shown = sorted(self.stamps[(topic, reason)])
            times = ", ".join(str(t) for t in shown) + (", ..." if count > len(shown) else "")
            of = f" of {n_read[topic]}" if topic in n_read else ""
            health.damage(f"topic {topic}: {count}{of} message(s) skipped, {reason} "
                          f"(log time {times} ns): {_one_line(self.examples[(topic, reason)])}")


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
        self.faults = _Faults()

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
        """Buffer one decoded sample; an implausible one is skipped and counted (returns '')."""
        values = (*force, *torque)
        fault = self.wrench_fault(values)
        if fault:
            self.faults.skip(topic, _IMPLAUSIBLE, msg.log_time_ns, fault)
            if not count:
                self.n_wrench -= 1
            return ""
        stamp_ns, source = self.stamp(topic, header_ns, msg.log_time_ns)
        rows = self.wrench_rows
        rows["stamp_ns"].append(stamp_ns)
        rows["log_time_ns"].append(msg.log_time_ns)
        rows["topic"].append(topic)
        rows["frame_id"].append(frame_id)
        for name, value in zip(("fx", "fy", "fz", "tx", "ty", "tz"), values, strict=True):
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

    def wrench_fault(self, values: Sequence[float]) -> str:
        """Why a wrench sample (fx, fy, fz, tx, ty, tz) is implausible ('' when it is not)."""
        cfg = self.config
        row = np.array([values], dtype=np.float64)
        if not implausible_wrench(row, cfg.max_force_n, cfg.max_torque_nm)[0]:
            return ""
        return _describe_wrench(row[0], cfg.max_force_n, cfg.max_torque_nm)

    def _decode_raw_wrenches(self, types: MessageTypes) -> None:
        groups: dict[int, list[tuple[Connection, int, bytes]]] = defaultdict(list)
        for item in self.wrench_raw:
            groups[item[0].id].append(item)
        self.wrench_raw.clear()
        cfg = self.config
        for items in groups.values():
            con = items[0][0]
            batch, rejected = split_wrench_batch([p for _, _, p in items], con.encoding)
            if rejected.size:  # unusual bytes: those one by one, with the generic fallback
                self._decode_one_by_one(types, [items[i] for i in rejected])
                keep = np.ones(len(items), np.bool_)
                keep[rejected] = False
                items = [items[i] for i in np.flatnonzero(keep)]
            if not items:
                continue
            logs = np.fromiter((t for _, t, _ in items), np.int64, len(items))
            header_ns = batch.header_stamp_ns
            v = batch.values
            frame_id: str | list[str] = batch.frame_id
            bad = implausible_wrench(v, cfg.max_force_n, cfg.max_torque_nm)
            if bad.any():
                for i in np.flatnonzero(bad):
                    self.faults.skip(con.topic, _IMPLAUSIBLE, int(logs[i]),
                                     _describe_wrench(v[i], cfg.max_force_n, cfg.max_torque_nm))
                self.n_wrench -= int(bad.sum())
                keep = ~bad
                if not keep.any():
                    continue
                logs, header_ns, v = logs[keep], header_ns[keep], v[keep]
                frame_id = [f for f, k in zip(batch.frame_id, keep, strict=True) if k]
            choice = cfg.time_sources.get(con.topic, cfg.time_source)
            n = len(logs)
            use_log = np.zeros(n, bool) if choice == "header" else (
                np.ones(n, bool) if choice == "log" else header_ns <= 0)
            self.topic_sources[con.topic].update(
                {"log"} if use_log.all() else ({"header"} if not use_log.any() else {"header", "log"}))
            self.run.writer().append("wrench", {
                "stamp_ns": np.where(use_log, logs, header_ns), "log_time_ns": logs, "topic": con.topic,
                "frame_id": frame_id, "fx": v[:, 0], "fy": v[:, 1], "fz": v[:, 2], "tx": v[:, 3],
                "ty": v[:, 4], "tz": v[:, 5]})

    def _decode_one_by_one(self, types: MessageTypes, items: list[tuple[Connection, int, bytes]]) -> None:
        """Decode buffered payloads the bulk reader declined; undecodable ones are skipped."""
        for c, log_ns, payload in items:
            raw = RawMessage(c, log_ns, payload)
            try:
                w = decode_wrench(raw, types)
            except DecodeError as err:
                self.faults.skip(c.topic, _UNDECODABLE, log_ns, _reason(str(err), c.topic, log_ns))
                self.n_wrench -= 1
                continue
            source = self.add_wrench(raw, c.topic, w.header_stamp_ns, w.frame_id, w.force_n,
                                     w.torque_nm, count=False)
            if source:
                self.topic_sources[c.topic].add(source)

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
            note = "already ingested (use --force to redo)" + _complete(store, cached, perception, push)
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
        if result.status == "exists" and result.run_id is not None:
            result = dataclasses.replace(
                result, message=result.message + _complete(store, result.run_id, perception, push))
        if push is not None and result.status in ("ingested", "damaged") and result.n_wrench:
            [pushes] = compute_push_events(store_root, push, [run_id.result()], force=True)
            result = dataclasses.replace(result, n_pushes=pushes.n_events,
                                         warnings=result.warnings + pushes.warnings)
        return result
    except (BagError, DecodeError) as err:
        return IngestResult(path, "failed", None, _one_line(str(err)), seconds=time.perf_counter() - t0)
    except OSError as err:
        return IngestResult(path, "failed", None, _one_line(f"{path}: {err.strerror or err}"),
                            seconds=time.perf_counter() - t0)


def _complete(store: Store, run_id: str, perception: PerceptionConfig | None, push: PushConfig | None
              ) -> str:
    """Compute what a stored run lacks of the stages asked for (its features under ``perception``,
    its push events under ``push``): a kill between the run's commit and theirs left them out, and
    this is how the next ingest completes the run. Returns a note on what was done ('' if nothing)."""
    note = ""
    if perception is not None and not store.has_run(run_id, scope_key=perception.key):
        [feat] = compute_features(store.root, perception, [run_id])
        note += f"; features {feat.status}" + (f": {feat.message}" if feat.message else "")
    if push is not None and not store.has_run(run_id, scope_key=config_hash(push)):
        tables = store.manifest(run_id).get("tables")
        wrench = tables.get("wrench") if isinstance(tables, dict) else None
        if isinstance(wrench, dict) and wrench.get("rows"):  # as a first ingest: push events need force data
            [pushes] = compute_push_events(store.root, push, [run_id])
            note += f"; push events {pushes.status} ({pushes.n_events})"
    return note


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
        except DecodeError as err:  # one bad message costs itself only: counted, named, skipped
            sink.faults.skip(con.topic, _UNDECODABLE, log_ns, _reason(str(err), con.topic, log_ns))
            continue
        if source:
            st.sources.add(source)
        if progress is not None and n_read % 2048 == 0:
            progress(n_read)
    sink.flush_all()
    for topic, sources in sink.topic_sources.items():
        stats[topic].sources.update(sources)
    sink.faults.report(health, {topic: st.n_read for topic, st in stats.items()})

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
    warnings = [_one_line(w) for w in health.warnings]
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
        "warnings": [warnings],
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
    return IngestResult(path, status, run_id, "; ".join(warnings), sink.n_frames, sink.n_wrench,
                        n_read, n_announced, tuple(warnings), time.perf_counter() - t0,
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
        for t in transforms:
            fault = _pose_fault(t.translation_m, t.rotation_xyzw, sink.config.max_position_m)
            if fault:  # one corrupt transform makes the whole message suspect
                sink.faults.skip(topic, _IMPLAUSIBLE, msg.log_time_ns,
                                 f"transform {t.parent_frame} -> {t.child_frame}: {fault}")
                return ""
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
    fault = _pose_fault(p.position_m, p.orientation_xyzw, sink.config.max_position_m)
    if fault:
        sink.faults.skip(topic, _IMPLAUSIBLE, msg.log_time_ns, f"pose in {p.frame_id}: {fault}")
        return ""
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


_UNDECODABLE = "cannot be decoded"
_IMPLAUSIBLE = "physically implausible values"
"""Reasons a message is skipped (one health line per topic and reason)."""


def _describe_wrench(row: npt.NDArray[np.float64], max_force_n: float, max_torque_nm: float) -> str:
    """Why the implausible sample ``row`` (fx, fy, fz, tx, ty, tz) is one, with its values."""
    names = ("fx", "fy", "fz", "tx", "ty", "tz")
    odd = [f"{n} = {v:.3g}" for n, v in zip(names, row.tolist(), strict=True) if not math.isfinite(v)]
    if odd:
        return ", ".join(odd) + " (not finite)"
    force, torque = row[:3].tolist(), row[3:].tolist()
    if any(abs(f) > max_force_n for f in force) or math.hypot(*force) > max_force_n:
        return (f"|force| = {_magnitude(force):.3g} N above the {max_force_n:g} N limit "
                f"(fx, fy, fz = {', '.join(f'{f:.3g}' for f in force)})")
    return (f"|torque| = {_magnitude(torque):.3g} N m above the {max_torque_nm:g} N m limit "
            f"(tx, ty, tz = {', '.join(f'{t:.3g}' for t in torque)})")


def _magnitude(vec: Sequence[float]) -> float:
    """The length of a finite vector, without overflow for huge components."""
    big = max(abs(c) for c in vec)
    return big * math.hypot(*(c / big for c in vec)) if big > 0 else 0.0


def _pose_fault(position: Sequence[float], quaternion: Sequence[float], max_position_m: float) -> str:
    """Why a translation (m) and quaternion (x, y, z, w) are implausible ('' when they are not)."""
    if not all(math.isfinite(c) for c in (*position, *quaternion)):
        return (f"not finite (translation {', '.join(f'{c:.3g}' for c in position)}; "
                f"quaternion {', '.join(f'{c:.3g}' for c in quaternion)})")
    if max(abs(c) for c in quaternion) < 1e-6:
        return "zero quaternion"
    distance = _magnitude(position)
    if distance > max_position_m:
        return f"{distance:.3g} m from the origin, beyond the {max_position_m:g} m limit"
    return ""


def _reason(text: str, topic: str, log_ns: int) -> str:
    """A decode error's text without the topic and time the health line names anyway."""
    text = text.replace(f" at {log_ns} ns", "")
    prefix = f"topic {topic!r}"
    if text.startswith(prefix):
        text = text[len(prefix):].lstrip(" :")
        if text.startswith("(") and (close := text.find("): ")) > 0:
            text = text[close + 3:]
    return text


def _one_line(text: str) -> str:
    """``text`` as one line: its first non-empty line, marked when more followed.

    Library errors sometimes carry whole message definitions; a status line needs the reason only.
    """
    lines = [line.strip() for line in str(text).splitlines() if line.strip()]
    if not lines:
        return ""
    first = lines[0] if len(lines[0]) <= _MAX_LINE else lines[0][: _MAX_LINE - 3] + "..."
    return first + (" [...]" if len(lines) > 1 else "")


_MAX_LINE = 300
"""Longest message kept on a status line, in characters."""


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
    with ProcessPoolExecutor(max_workers=jobs, initializer=_worker_init,
                             initargs=(os.getpid(),)) as pool:
        futures = [pool.submit(ingest_one, bag, store_root, config, force=force, perception=perception,
                               push=push) for bag in bags]
        for fut in futures:
            res = fut.result()
            results.append(res)
            if on_result is not None:
                on_result(res)
    return results


# -- worker processes ---------------------------------------------------------------------------

_PR_SET_PDEATHSIG = 1
_WATCH_S = 0.5
"""How often a worker checks that the ingest that started it is still alive."""


def _worker_init(main_pid: int) -> None:
    """Make a pool worker die with the ingest process that started it, whatever the start method.

    A SIGKILLed parent runs no cleanup, and pool workers would live on, reparented to init: on
    Linux the kernel sends SIGKILL to the worker when its parent dies (``PR_SET_PDEATHSIG``); a
    watchdog thread covers the rest (other systems, and the forkserver method, whose workers are
    children of the fork server rather than of the ingest). A worker whose parent is already gone
    when it starts exits at once. Killing a worker mid-run is safe: runs are committed atomically.
    """
    parent = os.getppid()
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no prctl: the watchdog alone
            pass
    if not _alive(main_pid, parent):  # the parent died before the death signal was armed
        os._exit(1)
    watchdog = threading.Thread(target=_watch, args=(main_pid, parent), name="ingest-watchdog",
                                daemon=True)
    watchdog.start()


def _watch(main_pid: int, parent: int) -> None:
    while _alive(main_pid, parent):
        time.sleep(_WATCH_S)
    os._exit(1)


def _alive(main_pid: int, parent: int) -> bool:
    """Whether this worker's parent and the ingest process (``main_pid``) are both still there."""
    if os.getppid() != parent:
        return False
    if main_pid == parent:
        return True
    try:
        os.kill(main_pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - the pid exists (reused by another user)
        return True
    return True
