"""The ingest use case: bag files -> decoded records -> store tables, one atomic run per input.

Only this module knows that ingest means io -> decode -> store. Each input is hashed (the run id),
read once in log-time order, decoded for the selected topics, and streamed into a run writer that
commits atomically; damaged inputs are read as far as possible and flagged.

A bag larger than ``split_bytes`` is read by parts (after ros_hadoop's RosbagInputFormat, which cuts
a ROS 1 bag into Spark tasks by its chunk index): the coordinating process hashes it, takes the
run's writer (its lock and staging directory) and cuts the bag into chunk ranges
(:meth:`workbench.io.BagReader.chunk_ranges`); each range is one task of :func:`run_each`
(:func:`ingest_part`: open the bag, read the range, decode it into a part directory inside the run's
staging directory, return its counts, topic statistics, skipped messages and health). When the last
part is back, the coordinator appends the parts' rows in range order (frame indexes shifted by the
frames of the earlier parts), merges their counts and health in the order a whole-bag read meets
them, writes the topics and runs rows and commits the run: one run, every table identical to a
whole-bag ingest. Until that commit the parts are staging only: a kill leaves no half run, and the
next ingest of the bag (or the sweep of the next writable open of the store) removes them and starts
clean. Features are computed from the committed run (as for a run stored by ``--no-features``), by
frame batches side by side (:func:`workbench.app.perception.compute_features`), and so are the push
events: the coordinator cuts, merges and commits, the tasks read and compute.

Perception's warnings (a cloud frame the tf does not reach) belong to the features: they are in the
features' provenance and the input's result line, not in the run's ``warnings``, so that a run's rows
are the same whether its features were computed while it was read or later.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from workbench import __version__
from workbench.app.config import IngestConfig, stored_config
from workbench.app.provenance import input_files, package_versions
from workbench.app.runloop import run_each
from workbench.app.runsink import (
    UNDECODABLE,
    AlreadyStoredError,
    LazyRun,
    MessageFaults,
    PartRun,
    RunSink,
    handler_for,
    one_line,
    skip_reason,
)
from workbench.core import (
    BagError,
    ClusterError,
    DecodeError,
    StoreError,
    UsageError,
    WorkbenchError,
    config_hash,
    deferred,
)
from workbench.decode import DECODED_TYPES, MessageKind, MessageTypes, message_kind
from workbench.io import BagReader, ChunkRange, Connection, Health, find_bags, open_bag
from workbench.store import InputKey, PartWriter, RunWriter, Store

if TYPE_CHECKING:
    from workbench.app.perception import FeatureSink, PerceptionConfig, compute_features
    from workbench.app.push import compute_push_events
    from workbench.features import PushConfig
else:  # the feature stages load when an ingest computes features: --no-features starts without them
    FeatureSink = deferred("workbench.app.perception", "FeatureSink")
    compute_features = deferred("workbench.app.perception", "compute_features")
    compute_push_events = deferred("workbench.app.push", "compute_push_events")

__all__ = ["IngestResult", "PartResult", "PartTask", "ingest", "ingest_one", "ingest_part",
           "select_connections"]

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


def select_connections(connections: Sequence[Connection], config: IngestConfig) -> dict[int, MessageKind]:
    """Connection id -> how its messages decode (the decoder registry's entry), for the topics the
    config selects.

    With no topics configured: every PointCloud2 and WrenchStamped topic, plus tf and PoseStamped
    topics (later stages need them). Named topics are taken whatever their type is among the decoded
    ones; a named topic of another type is an error.
    """
    chosen: dict[int, MessageKind] = {}
    wanted = set(config.topics)
    for con in connections:
        kind = message_kind(con.msgtype)
        if wanted:
            if con.topic not in wanted:
                continue
            if kind is None:
                msg = (f"topic {con.topic!r} has type {con.msgtype}, which ingest cannot decode "
                       f"(decoded types: {', '.join(sorted(DECODED_TYPES))})")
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


@dataclass
class _Tally:
    """What reading an input (or one chunk range of it) counted; parts add up to the whole."""

    n_read: int = 0
    first_ns: int | None = None
    last_ns: int | None = None
    n_frames: int = 0
    n_wrench: int = 0
    faults: MessageFaults = field(default_factory=MessageFaults)

    def add(self, other: _Tally) -> None:
        self.n_read += other.n_read
        self.n_frames += other.n_frames
        self.n_wrench += other.n_wrench
        if other.first_ns is not None:
            self.first_ns = other.first_ns if self.first_ns is None else min(self.first_ns, other.first_ns)
        if other.last_ns is not None:
            self.last_ns = other.last_ns if self.last_ns is None else max(self.last_ns, other.last_ns)
        self.faults.merge(other.faults)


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
            box: list[LazyRun] = []
            if perception is not None:
                pkey = perception.key
                # Perception's warnings (a cloud frame the tf does not reach) are the features', not
                # the run's: the run's rows are the same whether its features come now or later.
                features = FeatureSink(perception, lambda: box[0].features_writer(pkey), Health(),
                                       workers=frame_workers)
                stack.callback(features.close)
            hasher = stack.enter_context(ThreadPoolExecutor(max_workers=1))
            run_id: Future[str] = hasher.submit(files.content_hash)
            bag = _BagRead(reader, path, config, features, progress, t0)
            result = bag.into(store, run_id, files.size_bytes, force, box)
            store.remember_input(key, run_id.result())
        if result.status == "exists" and result.run_id is not None:
            result = dataclasses.replace(
                result, message=result.message + _complete(store, result.run_id, perception, push))
        return _with_pushes(result, store_root, push)
    except (BagError, DecodeError) as err:
        return IngestResult(path, "failed", None, one_line(str(err)), seconds=time.perf_counter() - t0)
    except OSError as err:
        return IngestResult(path, "failed", None, one_line(f"{path}: {err.strerror or err}"),
                            seconds=time.perf_counter() - t0)


def _with_pushes(result: IngestResult, store_root: Path, push: PushConfig | None,
                 cluster: str | None = None) -> IngestResult:
    """``result`` with the push events of its freshly stored run detected (under ``push``; a task of
    ``cluster`` when given)."""
    if push is None or result.status not in ("ingested", "damaged") or not result.n_wrench:
        return result
    assert result.run_id is not None
    [pushes] = compute_push_events(store_root, push, [result.run_id], force=True, cluster=cluster)
    return dataclasses.replace(result, n_pushes=pushes.n_events, warnings=result.warnings + pushes.warnings)


def _complete(store: Store, run_id: str, perception: PerceptionConfig | None, push: PushConfig | None,
              *, jobs: int = 1, cluster: str | None = None, frames_per_task: int = 0) -> str:
    """Compute what a stored run lacks of the stages asked for (its features under ``perception``,
    its push events under ``push``): a kill between the run's commit and theirs left them out, and
    this is how the next ingest completes the run. Returns a note on what was done ('' if nothing).
    With ``jobs > 1`` or a ``cluster`` the features of a run with more than ``frames_per_task``
    frames are computed by frame batches there (:func:`~workbench.app.perception.compute_features`)."""
    note = ""
    if perception is not None and not store.has_run(run_id, scope_key=perception.key):
        [feat] = compute_features(store.root, perception, [run_id], jobs=jobs, cluster=cluster,
                                  frames_per_task=frames_per_task)
        note += f"; features {feat.status}" + (f": {feat.message}" if feat.message else "")
    if push is not None and not store.has_run(run_id, scope_key=config_hash(push)):
        tables = store.manifest(run_id).get("tables")
        wrench = tables.get("wrench") if isinstance(tables, dict) else None
        if isinstance(wrench, dict) and wrench.get("rows"):  # as a first ingest: push events need force data
            [pushes] = compute_push_events(store.root, push, [run_id], cluster=cluster)
            note += f"; push events {pushes.status} ({pushes.n_events})"
    return note


class _BagRead:
    """One input read into one run: what is read, how each connection decodes, the topic counts."""

    def __init__(self, reader: Any, path: Path, config: IngestConfig, features: FeatureSink | None,
                 progress: Callable[[int], None] | None, t0: float) -> None:
        self.reader, self.path, self.config, self.features = reader, path, config, features
        self.progress, self.t0 = progress, t0
        self.connections: tuple[Connection, ...] = reader.connections
        self.health: Health = reader.health
        self.types = MessageTypes(self.connections)
        self.kinds = select_connections(self.connections, config)
        for con_id, reason in self.types.undecodable.items():
            con = next(c for c in self.connections if c.id == con_id)
            if con_id in self.kinds:
                self.health.warn(f"topic {con.topic} ({con.msgtype}): cannot decode, skipped: {reason}")
                del self.kinds[con_id]
        if not any(k.kind in PRIMARY_KINDS for k in self.kinds.values()):
            self.health.warn("no PointCloud2 or WrenchStamped topic selected in this input")
        self.stats: dict[str, _TopicStats] = {}
        for con in self.connections:
            st = self.stats.setdefault(con.topic, _TopicStats(con.msgtype))
            if con.n_announced is not None:
                st.n_announced = (st.n_announced or 0) + con.n_announced

    def into(self, store: Store, run_id: Future[str], size_bytes: int, force: bool,
             run_box: list[LazyRun]) -> IngestResult:
        """Read the input into a run of ``store`` (its id still being hashed) and commit it."""
        with ExitStack() as stack:
            run = LazyRun(store, run_id, force, stack)
            run_box.append(run)
            try:
                sink = RunSink(run, self.config, self.features, self.types)
                tally = self.read(sink)
                return self.commit(run.run_id, run.writer(), tally, size_bytes)
            except AlreadyStoredError:
                return IngestResult(self.path, "exists", run.run_id, "already ingested (same content)",
                                    seconds=time.perf_counter() - self.t0)

    def read(self, sink: RunSink, chunk_range: ChunkRange | None = None) -> _Tally:
        """Every message (of ``chunk_range`` only, when given) in log-time order into ``sink``; what
        was counted. Skipped messages are in the tally's faults, not yet in the health."""
        n_read = 0
        first_ns = _NO_TIME
        last_ns = -_NO_TIME
        # One handler per connection, chosen once: the hot loop only counts and dispatches.
        handlers = {con.id: handler_for(sink, self.types, kind, con) for con in self.connections
                    if (kind := self.kinds.get(con.id)) is not None}
        topic_stats = {con.id: self.stats[con.topic] for con in self.connections}
        progress = self.progress
        for msg in self.reader.messages(chunk_range=chunk_range):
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
                sink.faults.skip(con.topic, UNDECODABLE, log_ns, skip_reason(str(err), con.topic, log_ns))
                continue
            if source:
                st.sources.add(source)
            if progress is not None and n_read % 2048 == 0:
                progress(n_read)
        sink.flush_all()
        for topic, sources in sink.topic_sources.items():
            self.stats[topic].sources.update(sources)
        return _Tally(n_read, first_ns if n_read else None, last_ns if n_read else None, sink.n_frames,
                      sink.n_wrench, sink.faults)

    def _span(self, seen: tuple[int | None, int | None]) -> tuple[int | None, int | None]:
        """The run's start and end: the bag summary's, widened to the log times seen."""
        summary = self.reader.summary
        start_ns = summary.start_ns if summary.start_ns is not None else seen[0]
        end_ns = summary.end_ns if summary.end_ns is not None else seen[1]
        if seen[0] is not None and (start_ns is None or seen[0] < start_ns):
            start_ns = seen[0]
        if seen[1] is not None and (end_ns is None or seen[1] > end_ns):
            end_ns = seen[1]
        return start_ns, end_ns

    def commit(self, run_id: str, writer: RunWriter, tally: _Tally, size_bytes: int,
               features_key: str | None = None) -> IngestResult:
        """Write the run's topics and runs rows, commit the run, then its features (``features_key``:
        the config of the features that this ingest computes from the committed run instead)."""
        health, stats, config, features, path = self.health, self.stats, self.config, self.features, self.path
        tally.faults.report(health, {topic: st.n_read for topic, st in stats.items()})
        n_read = tally.n_read
        seen = (tally.first_ns, tally.last_ns)
        n_announced = _announced_total(self.reader, stats)
        if n_announced is not None and n_read < n_announced and not health.damaged:
            health.warn(f"read {n_read} of {n_announced} announced messages")
        start_ns, end_ns = self._span(seen)
        warnings = [one_line(w) for w in health.warnings]
        status_health = "damaged" if health.damaged else ("warnings" if health.warnings else "ok")
        selected_topics = {c.topic for c in self.connections if c.id in self.kinds}
        topic_names = sorted(stats)
        writer.append("topics", {
            "run_id": [run_id] * len(topic_names),
            "topic": topic_names,
            "msgtype": [stats[t].msgtype for t in topic_names],
            "n_messages": [stats[t].n_read for t in topic_names],
            "n_announced": [stats[t].n_announced for t in topic_names],
            "time_source": [_source_label(stats[t].sources) for t in topic_names],
            "selected": [t in selected_topics for t in topic_names],
            "decodable": [not any(c.topic == t and c.id in self.types.undecodable for c in self.connections)
                          for t in topic_names],
            "note": [None] * len(topic_names),
        })
        summary = self.reader.summary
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
            "n_frames": [tally.n_frames],
            "n_wrench": [tally.n_wrench],
            "health": [status_health],
            "warnings": [warnings],
            "ingested_at_ns": [time.time_ns()],
            "workbench_version": [__version__],
            "config_json": [json.dumps(stored_config(config), sort_keys=True)],
            "features_config_hash": [features_key if features is None else features.key],
        })
        writer.set_provenance(source_path=str(path.resolve()), config=stored_config(config),
                              versions=package_versions())
        writer.commit()
        message = "; ".join(warnings)
        if features is not None:
            perceived = features.health.warnings
            features.finish({"source_path": str(path.resolve()),
                             "warnings": list(dict.fromkeys([*health.warnings, *perceived]))})
            if perceived:
                message = "; ".join(m for m in (message, "features: " + "; ".join(perceived)) if m)
        status: Status = "damaged" if health.damaged else "ingested"
        return IngestResult(path, status, run_id, message, tally.n_frames, tally.n_wrench,
                            n_read, n_announced, tuple(warnings), time.perf_counter() - self.t0,
                            features.n_obstacles if features is not None else None,
                            features.seconds if features is not None else 0.0)


_NO_TIME = 2**64
"""Start value of the earliest log time seen (larger than any uint64 time in a bag)."""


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
           on_result: Callable[[IngestResult], None] | None = None,
           cluster: str | None = None) -> list[IngestResult]:
    """Ingest every bag found under ``paths`` (files and folders, searched recursively).

    Inputs are processed in ``jobs`` worker processes; results come back in input order and are
    also passed to ``on_result`` as each finishes. ``perception`` computes the features of every
    frame with that config (``None``: decoded data only; ``workbench features`` can add them later);
    ``push`` detects the push events of each run's force stream (``workbench push-events`` later).
    With ``jobs > 1`` (or on a cluster) a bag larger than ``config.split_bytes`` is read by one task
    per chunk range, merged into one run (see the module docstring). With ``cluster``
    (:func:`~workbench.app.runloop.run_each`) each bag (or part) is a task of that Dask cluster, its
    paths absolute (the workers may run elsewhere) and ``jobs`` unused.
    """
    bags = find_bags(list(paths))
    if cluster is not None:
        bags, store_root = [b.absolute() for b in bags], Path(store_root).absolute()
    check_topics(bags, config.topics)
    Store.open(store_root, create=True)
    work = functools.partial(ingest_one, store_root=store_root, config=config, force=force,
                             perception=perception, push=push)
    # One bag at a time here: its frames' features then use the worker processes instead.
    here = functools.partial(work, frame_workers=jobs if jobs > 1 else 0)
    with ExitStack() as stack:
        if cluster is not None:  # one client for the bags, their parts and their frame batches
            from workbench.app.cluster import session

            stack.enter_context(session(cluster))
        # Parts pay off only when they run side by side: with one worker a bag is read whole.
        side_by_side = jobs > 1 or cluster is not None
        splits = {bag: plan for bag in bags if side_by_side
                  and (plan := _SplitIngest.plan(bag, store_root, config, force, stack)) is not None}
        if not splits:
            return run_each(bags, work, jobs=jobs, on_result=on_result, on_fault=_bag_fault, in_process=here,
                            progress="ingest", describe=_describe, cluster=cluster, shared=store_root)
        tasks: list[Path | PartTask] = []
        for bag in bags:
            tasks.extend(splits[bag].tasks() if bag in splits else [bag])
        results: list[IngestResult] = []

        def settled(result: IngestResult | PartResult) -> None:
            if isinstance(result, PartResult):
                plan = splits[result.path]
                if not plan.add(result):
                    return
                result = plan.finish(perception, push, jobs, cluster)
            results.append(result)
            if on_result is not None:
                on_result(result)

        run_each(tasks, functools.partial(_task, whole=work), jobs=jobs, on_result=settled,
                 on_fault=_task_fault, in_process=functools.partial(_task, whole=here), progress="ingest",
                 describe=_describe, cluster=cluster, shared=store_root)
        return results


@dataclass(frozen=True)
class PartTask:
    """One chunk range of a large bag, to be read into the part directory ``directory``.

    Plain data: it pickles, to run in a worker process (or on a cluster worker that sees the store).
    ``bag_bytes`` is the bag's size when it was cut, to refuse a bag that changed since.
    """

    path: Path
    chunk_range: ChunkRange
    directory: Path
    config: IngestConfig
    bag_bytes: int

    def __str__(self) -> str:
        return f"{self.path} (part {self.chunk_range.index + 1})"


@dataclass(frozen=True)
class PartResult:
    """What one part's task read: counts, topic statistics, skipped messages and the reader's health.

    ``error`` is set when the part could not be read at all (the bag changed or went away since it
    was cut, the part directory cannot be written); the whole input then fails and nothing is stored.
    """

    path: Path
    index: int
    directory: Path
    tally: _Tally
    topics: dict[str, tuple[int, frozenset[str]]]
    warnings: tuple[str, ...]
    damaged: bool
    seconds: float
    error: str = ""


def _task(task: Path | PartTask, whole: Callable[[Path], IngestResult]) -> IngestResult | PartResult:
    return ingest_part(task) if isinstance(task, PartTask) else whole(task)


def _task_fault(task: Path | PartTask, err: BaseException) -> IngestResult | PartResult:
    """The failure of a task that never returned: its worker died (a process pool broken by a killed
    worker; Dask workers that kept dying on it, after the retries). That input fails (a part fails its
    whole input, nothing of it is stored); the other inputs go on. Any other error is raised: bad input
    is already each task's own failed result, and a store error stops the command."""
    from concurrent.futures.process import BrokenProcessPool

    if not isinstance(err, (BrokenProcessPool, ClusterError)):
        raise err
    reason = one_line(str(err)) if isinstance(err, ClusterError) else (  # that names the task already
        f"{task}: the worker process reading it died (killed, or out of memory?); ingest it again")
    if isinstance(task, PartTask):
        return PartResult(task.path, task.chunk_range.index, task.directory, _Tally(), {}, (), True, 0.0,
                          reason)
    return IngestResult(task, "failed", None, reason)


def _bag_fault(bag: Path, err: BaseException) -> IngestResult:
    """:func:`_task_fault` of a whole-bag task."""
    result = _task_fault(bag, err)
    assert isinstance(result, IngestResult)
    return result


def _describe(result: IngestResult | PartResult) -> str:
    if isinstance(result, PartResult):
        return f"{Path(result.path).name} part {result.index + 1}" + (" failed" if result.error else "")
    return f"{Path(result.path).name} {result.status}"


def ingest_part(task: PartTask) -> PartResult:
    """Read one chunk range of a bag into its part directory; never raises for bad input.

    The bag is opened as a whole-bag ingest opens it (same connections, decoders and index warnings);
    only the range's chunks are read, and the rows go to a :class:`workbench.store.PartWriter`
    (which first removes what an earlier try of this part left behind).
    """
    t0 = time.perf_counter()
    rng = task.chunk_range

    def failed(message: str) -> PartResult:
        return PartResult(task.path, rng.index, task.directory, _Tally(), {}, (), True,
                          time.perf_counter() - t0, one_line(message))

    try:
        with open_bag(task.path) as reader:
            if reader.summary.size_bytes != task.bag_bytes:
                return failed(f"{task.path}: changed while it was being ingested by parts; ingest it again")
            bag = _BagRead(reader, task.path, task.config, None, None, t0)
            with PartWriter(task.directory) as writer:
                tally = bag.read(RunSink(PartRun(writer), task.config, None, bag.types), rng)
            topics = {topic: (st.n_read, frozenset(st.sources)) for topic, st in bag.stats.items()}
            return PartResult(task.path, rng.index, task.directory, tally, topics,
                              tuple(reader.health.warnings), reader.health.damaged, time.perf_counter() - t0)
    except (BagError, DecodeError, StoreError) as err:
        return failed(str(err))
    except OSError as err:
        return failed(f"{task.path}: {err.strerror or err}")


class _SplitIngest:
    """A large input read by parts, the coordinator's side: its reader, the run's writer, the parts."""

    def __init__(self, path: Path, store: Store, config: IngestConfig, reader: BagReader,
                 writer: RunWriter, ranges: tuple[ChunkRange, ...], key: InputKey, size_bytes: int,
                 t0: float) -> None:
        self.path, self.store, self.config, self.reader, self.writer = path, store, config, reader, writer
        self.ranges, self.key, self.size_bytes, self.t0 = ranges, key, size_bytes, t0
        self.bag = _BagRead(reader, path, config, None, None, t0)  # its warnings come first, as in one read
        self.parts: list[PartResult] = []

    @classmethod
    def plan(cls, path: Path, store_root: Path, config: IngestConfig, force: bool,
             stack: ExitStack) -> _SplitIngest | None:
        """The split of ``path`` when it is larger than ``config.split_bytes`` and has an index to cut
        by, else None: then :func:`ingest_one` reads it whole (and reports what cannot be read or is
        stored already). A bag whose index is damaged is read whole too: its health then comes from
        one recovery scan, not one per part. Reader and writer stay open (on ``stack``) until the merge.
        """
        if config.split_bytes <= 0:
            return None
        t0 = time.perf_counter()
        try:
            files = input_files(path)
            if files.size_bytes <= config.split_bytes:
                return None
            store = Store.open(store_root, create=True)
            key = InputKey.of(path)
            cached = None if force else store.lookup_input(key)
            if cached is not None and store.has_run(cached):
                return None
            with ExitStack() as local:
                reader = local.enter_context(open_bag(path))
                ranges = reader.chunk_ranges(config.split_bytes)
                if len(ranges) < 2 or reader.health.damaged:
                    return None
                writer = local.enter_context(store.begin_run(files.content_hash(), force=force))
                if writer.already_committed:
                    return None
                plan = cls(path, store, config, reader, writer, ranges, key, files.size_bytes, t0)
                stack.enter_context(local.pop_all())
                return plan
        except (BagError, DecodeError, OSError):
            return None

    def tasks(self) -> list[PartTask]:
        return [PartTask(self.path, rng, self.writer.part_dir(rng.index), self.config,
                         self.reader.summary.size_bytes) for rng in self.ranges]

    def add(self, part: PartResult) -> bool:
        """Take one part's result; whether every part is back."""
        self.parts.append(part)
        return len(self.parts) == len(self.ranges)

    def finish(self, perception: PerceptionConfig | None, push: PushConfig | None, jobs: int,
               cluster: str | None) -> IngestResult:
        """Merge the parts and commit the run, then compute the stages asked for from the stored run:
        its features by frame batches and its push events, as tasks of ``jobs`` worker processes or of
        ``cluster`` (this process merges and commits)."""
        result = self._merge(None if perception is None else perception.key)
        if result.run_id is None:
            return result
        self.store.remember_input(self.key, result.run_id)
        t0 = time.perf_counter()
        note = _complete(self.store, result.run_id, perception, None, jobs=jobs, cluster=cluster,
                         frames_per_task=self.config.frames_per_task).removeprefix("; ")
        if perception is not None and self.store.has_run(result.run_id, scope_key=perception.key):
            provenance = self.store.manifest(result.run_id, perception.key).get("provenance")
            n_obstacles = provenance.get("n_obstacles") if isinstance(provenance, dict) else None
            n_obstacles = n_obstacles if isinstance(n_obstacles, int) else None
            result = dataclasses.replace(result, n_obstacles=n_obstacles,
                                         features_s=time.perf_counter() - t0)
        result = _with_pushes(result, self.store.root, push, cluster)
        return dataclasses.replace(result, message="; ".join(m for m in (result.message, note) if m),
                                   seconds=time.perf_counter() - self.t0)

    def _merge(self, features_key: str | None) -> IngestResult:
        writer, bag = self.writer, self.bag
        parts = sorted(self.parts, key=lambda p: p.index)
        failed = next((p for p in parts if p.error), None)
        if failed is not None:
            writer.abort()
            return IngestResult(self.path, "failed", None, failed.error,
                                seconds=time.perf_counter() - self.t0)
        tally = _Tally()
        for part in parts:
            shift = tally.n_frames  # a later part's frames (and the tf read among them) follow earlier ones
            writer.append_part(part.directory, {"frame_index": shift, "frames_before": shift})
            tally.add(part.tally)
            for warning in part.warnings:
                bag.health.warn(warning)
            bag.health.damaged = bag.health.damaged or part.damaged
            for topic, (n_read, sources) in part.topics.items():
                stats = bag.stats[topic]
                stats.n_read += n_read
                stats.sources.update(sources)
        return bag.commit(writer.run_id, writer, tally, self.size_bytes, features_key)
