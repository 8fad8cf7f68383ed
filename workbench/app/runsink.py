"""Where ingest puts what it decodes: a run's records in column batches, streamed to its writer.

:class:`RunSink` buffers the decoded records of one input (frames and their viewing copy, wrench
samples, tf, poses) and hands them to the run writer a batch at a time; :func:`handler_for` picks,
once per connection, what decodes its messages into the sink (by the record kind the decoder
registry gives its message type). A message that cannot be decoded, or holds physically implausible
values, is skipped and counted in :class:`MessageFaults` (one health line per topic and reason).
"""

from __future__ import annotations

import bisect
import math
from collections import Counter, defaultdict
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from contextlib import ExitStack
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import numpy.typing as npt

from workbench.app.config import IngestConfig
from workbench.core import DecodeError
from workbench.decode import (
    WRENCH_STAMPED,
    MessageKind,
    MessageTypes,
    PointCloud,
    RecordKind,
    choose_stamp,
    choose_stamps,
    decode_wrench,
    implausible_wrench,
    split_wrench_batch,
    xyz_bounds,
)
from workbench.features import viewing_copy
from workbench.io import Connection, Health, RawMessage
from workbench.store import PartWriter, RunWriter, Store, TableData

if TYPE_CHECKING:
    from workbench.app.perception import FeatureSink

__all__ = ["UNDECODABLE", "AlreadyStoredError", "LazyRun", "MessageFaults", "PartRun", "RowTarget", "RunSink",
           "handler_for", "one_line", "skip_reason"]



class AlreadyStoredError(Exception):
    """The input's run was committed meanwhile (another process, or a copy under another name): ingest's
    control flow, never seen outside it."""


class LazyRun:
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
                raise AlreadyStoredError(self.run_id)
            self._writer = writer
        return self._writer

    def features_writer(self, key: str) -> RunWriter:
        """The writer of this run's features under config ``key`` (replaces stale ones)."""
        if self._features is None:
            self.writer()
            self._features = self.stack.enter_context(
                self.store.begin_run(self.run_id, scope_key=key, force=True))
        return self._features


class Appender(Protocol):
    """What takes a sink's rows: a run's writer or a part's."""

    def append(self, table: str, columns: TableData) -> None: ...


class RowTarget(Protocol):
    """Where a :class:`RunSink` sends its batches: a run (:class:`LazyRun`) or one part of it."""

    @property
    def ready(self) -> bool: ...

    def writer(self) -> Appender: ...


class PartRun:
    """One part of a run (a chunk range of a large bag), written by its own task into a part directory."""

    def __init__(self, writer: PartWriter) -> None:
        self._writer = writer

    @property
    def ready(self) -> bool:
        return True

    def writer(self) -> PartWriter:
        return self._writer


class MessageFaults:
    """Messages skipped while decoding, per topic and reason: counted, with their earliest log times.

    Each (topic, reason) becomes one health line at the end of the input, and makes the run
    damaged: what was stored is less than what the bag holds. What a line says does not depend on
    when the skips were found (wrench payloads are decoded a batch at a time): the lines come in the
    order of their earliest log time and name the :data:`SHOWN` earliest log times and the reason of
    the earliest message, so the parts of a split bag, once merged (:meth:`merge`), give the whole
    bag's lines.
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
        if not shown or log_ns < shown[0]:
            self.examples[key] = example
        if len(shown) < self.SHOWN or log_ns < shown[-1]:
            bisect.insort(shown, log_ns)
            del shown[self.SHOWN:]

    def merge(self, other: MessageFaults) -> None:
        """Add the skips counted in ``other`` (another part of the same input)."""
        for key, count in other.counts.items():
            self.counts[key] += count
            shown = self.stamps.setdefault(key, [])
            theirs = other.stamps[key]
            if not shown or (theirs and theirs[0] < shown[0]):
                self.examples[key] = other.examples[key]
            shown[:] = sorted(shown + theirs)[: self.SHOWN]

    def report(self, health: Health, n_read: dict[str, int]) -> None:
        order = sorted(self.counts, key=lambda key: (self.stamps[key][0], key))
        for topic, reason in order:
            count = self.counts[(topic, reason)]
            shown = self.stamps[(topic, reason)]
            times = ", ".join(str(t) for t in shown) + (", ..." if count > len(shown) else "")
            of = f" of {n_read[topic]}" if topic in n_read else ""
            health.damage(f"topic {topic}: {count}{of} message(s) skipped, {reason} "
                          f"(log time {times} ns): {one_line(self.examples[(topic, reason)])}")


_CLOUD_FLUSH_POINTS = 250_000
"""Viewing-copy points handed to the store at once when its writer is open (near a row group)."""

def _as_column(value: Any, n: int) -> np.ndarray:
    """A column of ``n`` rows: an array as it is, a string repeated, a list of strings as objects."""
    if isinstance(value, np.ndarray):
        return value
    return np.full(n, value, dtype=object) if isinstance(value, str) else np.asarray(value, dtype=object)


class RunSink:
    """Accumulates decoded records in column batches and streams them to the run writer."""

    def __init__(self, run: RowTarget, config: IngestConfig, features: FeatureSink | None,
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
        self.faults = MessageFaults()

    def stamp(self, topic: str, header_ns: int, log_ns: int) -> tuple[int, str]:
        """The time of a message of ``topic`` under the configured time source, and the source."""
        return choose_stamp(self.config.time_sources.get(topic, self.config.time_source), header_ns, log_ns)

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
            view = viewing_copy(xyz, self.config.view_max_points, self.config.view_voxel_m)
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
        """Decode the buffered wrench payloads a connection at a time and write them in the order they
        were read (log-time order across topics), so that the rows do not depend on where a batch
        ends: a bag read by chunk ranges gives the rows of a whole-bag read."""
        groups: dict[int, list[int]] = defaultdict(list)
        for i, item in enumerate(self.wrench_raw):
            groups[item[0].id].append(i)
        raw, self.wrench_raw = self.wrench_raw, []
        decoded = [d for positions in groups.values()
                   if (d := self._decode_wrench_group(types, raw, positions)) is not None]
        if len(decoded) == 1:
            self.run.writer().append("wrench", decoded[0][1])
        elif decoded:
            where = np.concatenate([pos for pos, _ in decoded])
            order = np.argsort(where, kind="stable")
            self.run.writer().append("wrench", {
                name: np.concatenate([_as_column(cols[name], len(pos)) for pos, cols in decoded])[order]
                for name in decoded[0][1]})

    def _decode_wrench_group(self, types: MessageTypes, raw: list[tuple[Connection, int, bytes]],
                             positions: list[int]) -> tuple[np.ndarray, dict[str, Any]] | None:
        """The wrench rows of one connection's buffered payloads (and their positions in the buffer);
        None when none is left (undecodable or implausible samples are skipped and counted)."""
        items = [raw[i] for i in positions]
        where = np.asarray(positions, np.int64)
        cfg = self.config
        con = items[0][0]
        batch, rejected = split_wrench_batch([p for _, _, p in items], con.encoding)
        if rejected.size:  # unusual bytes: those one by one, with the generic fallback
            self._decode_one_by_one(types, [items[i] for i in rejected])
            keep = np.ones(len(items), np.bool_)
            keep[rejected] = False
            items = [items[i] for i in np.flatnonzero(keep)]
            where = where[keep]
        if not items:
            return None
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
                return None
            logs, header_ns, v, where = logs[keep], header_ns[keep], v[keep], where[keep]
            frame_id = [f for f, k in zip(batch.frame_id, keep, strict=True) if k]
        stamps, use_log = choose_stamps(cfg.time_sources.get(con.topic, cfg.time_source), header_ns, logs)
        self.topic_sources[con.topic].update(
            {"log"} if use_log.all() else ({"header"} if not use_log.any() else {"header", "log"}))
        return where, {
            "stamp_ns": stamps, "log_time_ns": logs, "topic": con.topic,
            "frame_id": frame_id, "fx": v[:, 0], "fy": v[:, 1], "fz": v[:, 2], "tx": v[:, 3],
            "ty": v[:, 4], "tz": v[:, 5]}

    def _decode_one_by_one(self, types: MessageTypes, items: list[tuple[Connection, int, bytes]]) -> None:
        """Decode buffered payloads the bulk reader declined; undecodable ones are skipped."""
        for c, log_ns, payload in items:
            raw = RawMessage(c, log_ns, payload)
            try:
                w = decode_wrench(raw, types)
            except DecodeError as err:
                self.faults.skip(c.topic, UNDECODABLE, log_ns, skip_reason(str(err), c.topic, log_ns))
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


Handler = Callable[[RawMessage], str]
"""Decodes one message of a connection into the sink; returns the time source used ('' if none)."""


def handler_for(sink: RunSink, types: MessageTypes, decoder: MessageKind, con: Connection) -> Handler:
    """What decodes the messages of ``con`` (with ``decoder``, the registry's entry of its message
    type) into ``sink``: chosen once per connection, so the read loop only dispatches."""
    if decoder.kind == "wrench" and types.has_layout(con, WRENCH_STAMPED):
        return sink.add_wrench_raw  # decoded in bulk at the next flush
    make = _HANDLERS[decoder.kind]
    return lambda msg: make(sink, decoder.decode_geometry(msg, types), msg)


def _cloud(sink: RunSink, cloud: Any, msg: RawMessage) -> str:
    return sink.add_cloud(msg, cloud)


def _wrench(sink: RunSink, w: Any, msg: RawMessage) -> str:
    return sink.add_wrench(msg, msg.connection.topic, w.header_stamp_ns, w.frame_id, w.force_n, w.torque_nm)


def _transforms(sink: RunSink, transforms: Any, msg: RawMessage) -> str:
    """tf records (static ones from a ``/tf_static`` topic, as the decoder marks them)."""
    topic = msg.connection.topic
    for t in transforms:
        fault = _pose_fault(t.translation_m, t.rotation_xyzw, sink.config.max_position_m)
        if fault:  # one corrupt transform makes the whole message suspect
            sink.faults.skip(topic, _IMPLAUSIBLE, msg.log_time_ns,
                             f"transform {t.parent_frame} -> {t.child_frame}: {fault}")
            return ""
    if sink.features is not None:
        sink.features.add_transforms(transforms)
    rows = sink.tf_rows
    for t in transforms:
        rows["stamp_ns"].append(t.stamp_ns)
        rows["parent_frame"].append(t.parent_frame)
        rows["child_frame"].append(t.child_frame)
        rows["static"].append(t.static)
        for name, v in zip(("tx", "ty", "tz"), t.translation_m, strict=True):
            rows[name].append(v)
        for name, v in zip(("qx", "qy", "qz", "qw"), t.rotation_xyzw, strict=True):
            rows[name].append(v)
        rows["frames_before"].append(sink.n_frames)  # what the features of each frame were given
    return ""


def _pose(sink: RunSink, p: Any, msg: RawMessage) -> str:
    topic = msg.connection.topic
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


_HANDLERS: dict[RecordKind, Callable[[RunSink, Any, RawMessage], str]] = {
    "cloud": _cloud,
    "wrench": _wrench,
    "tf": _transforms,
    "pose": _pose,
}
"""What each kind of decoded record does in the sink."""


UNDECODABLE = "cannot be decoded"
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


def skip_reason(text: str, topic: str, log_ns: int) -> str:
    """A decode error's text without the topic and time the health line names anyway."""
    text = text.replace(f" at {log_ns} ns", "")
    prefix = f"topic {topic!r}"
    if text.startswith(prefix):
        text = text[len(prefix):].lstrip(" :")
        if text.startswith("(") and (close := text.find("): ")) > 0:
            text = text[close + 3:]
    return text


def one_line(text: str) -> str:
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


