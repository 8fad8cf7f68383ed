"""Perception inside ingest and ``workbench features``: clouds -> robot frame -> obstacles table.

A cloud reaches the features through :mod:`workbench.app.frames` (the one frame source): carried into
the gravity-aligned robot frame (``base_link`` by default) through the bag's own tf when it connects
the two frames, else through a configured fixed camera extrinsic, and handed to the pure
:func:`workbench.features.compute_frame_features`. Rows go to the ``obstacles`` table of the store's
features scope, keyed by the hash of the feature config, so several configs coexist; the points of
the last frame with a target obstacle go to ``target_points`` (what replay builds its twin from).

A frame is perceived with the transforms read before it in the bag: so it is during ingest, and so
it is when the features are computed again from a stored run, whose ``tf`` rows record how many
frames were read before each (:class:`StoredTransforms`). That is what lets a run's frames be
computed by batches that start anywhere (:class:`FeatureBatch`) and still give the rows of one pass.
"""

from __future__ import annotations

import dataclasses
import functools
import multiprocessing
import time
from collections import defaultdict, deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from workbench.app.config import FRAMES_PER_TASK_DEFAULT
from workbench.app.faults import SkippedRun, fault_reason, skipped_from
from workbench.app.frames import FramesConfig, FrameSource, perceive, read_frames
from workbench.app.runloop import run_each
from workbench.app.runsink import one_line
from workbench.core import StoreError, WorkbenchError, config_hash, load_config
from workbench.decode import PointCloud, Transform
from workbench.features import LABEL_GROUND, FeatureConfig, FrameFeatures, load_compiled_kernels
from workbench.io import ChunkRange, Health, open_bag
from workbench.store import TABLES, PartWriter, RunWriter, Store

__all__ = [
    "FRAMES_PER_TASK",
    "OBSTACLE_FIELDS",
    "FeatureBatch",
    "FeatureBatchResult",
    "FeatureRunResult",
    "FeatureSink",
    "FramesConfig",
    "PerceptionConfig",
    "StoredTransforms",
    "compute_features",
    "features_batch",
    "load_perception_config",
    "skipped_features",
]

_ROW_KEYS = ("run_id", "stamp_ns", "frame_index", "topic", "config_hash")
OBSTACLE_FIELDS = tuple(c.name for c in TABLES["obstacles"].columns if c.name not in _ROW_KEYS)
"""The columns of an obstacle row that come from :class:`workbench.features.ObstacleFeatures` (the
``obstacles`` table's schema is their one declaration; the rest say which frame and config)."""


@dataclass(frozen=True)
class PerceptionConfig:
    """The ``[features]`` section (feature hyperparameters) and ``[frames]`` section of a config."""

    features: FeatureConfig = field(default_factory=FeatureConfig)
    frames: FramesConfig = field(default_factory=FramesConfig)

    @property
    def key(self) -> str:
        """The config hash that keys the features scope of the store."""
        return config_hash(self)


def load_perception_config(path: Path | None, profile: str | None = None) -> PerceptionConfig:
    """``[features]`` and ``[frames]`` of a TOML file; the ``[features]`` keys override a named profile
    (default ``paper``)."""
    from workbench.features import PROFILES

    base = PROFILES.get(profile or "paper")
    if base is None:
        from workbench.core import UsageError

        raise UsageError(f"unknown feature profile {profile!r}; choose one of {', '.join(PROFILES)}")
    features = load_config(FeatureConfig, path, section="features", base=base)
    frames = load_config(FramesConfig, path, section="frames")
    return PerceptionConfig(features=features, frames=frames)


@dataclass
class _TargetFrame:
    """The last frame seen with a target obstacle: the cloud in its own frame and the matrix."""

    frame_index: int
    stamp_ns: int
    topic: str
    xyz: npt.NDArray[np.float32]
    matrix: npt.NDArray[np.float64]
    features: FrameFeatures | None


class FeatureSink:
    """Computes the features of each cloud handed to it and streams obstacle rows to the store.

    ``writer`` opens the features-scope writer on first use (so the run id can still be pending).
    The last frame with a target obstacle is kept, and :meth:`finish` stores its target and ground
    points (``target_points``).
    """

    def __init__(self, config: PerceptionConfig, writer: Callable[[], RunWriter | PartWriter], health: Health,
                 batch_rows: int = 4096, workers: int = 0) -> None:
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None
        self._pending: deque[tuple[int, int, str, npt.NDArray[np.float32], npt.NDArray[np.float64],
                                   Future[FrameFeatures]]] = deque()
        load_compiled_kernels()  # once per process; forked workers inherit them
        if workers > 1:
            # Fork before any other thread of ours starts (the caller makes the sink first); every
            # worker is started by the warm-up, so none is forked later beside the hashing thread.
            self._pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork"),
                                             initializer=_init_worker)
            for fut in [self._pool.submit(_warm_up) for _ in range(workers)]:
                fut.result()
        self.config = config
        self.key = config.key
        self._writer = writer
        self.health = health
        self.batch_rows = batch_rows
        self.source = FrameSource(config.frames, health)
        self.rows: dict[str, list[Any]] = defaultdict(list)
        self.n_frames = 0
        self.n_obstacles = 0
        self.seconds = 0.0
        self._target: _TargetFrame | None = None

    def add_transforms(self, transforms: Sequence[Transform]) -> None:
        self.source.add_transforms(transforms)

    def add_cloud(self, frame_index: int, stamp_ns: int, topic: str, cloud: PointCloud) -> None:
        t0 = time.perf_counter()
        m = self.source.robot_matrix(cloud.frame_id, stamp_ns)
        if self._pool is not None:
            fut = self._pool.submit(perceive, cloud.xyz, m, self.config.features, labels=False)
            self._pending.append((frame_index, stamp_ns, topic, cloud.xyz, m, fut))
            while len(self._pending) > 2 * self.workers:
                self._collect()
        else:
            feats = perceive(cloud.xyz, m, self.config.features)
            self._emit(frame_index, stamp_ns, topic, cloud.xyz, m, feats)
        self.seconds += time.perf_counter() - t0

    def _collect(self) -> None:
        frame_index, stamp_ns, topic, xyz, m, fut = self._pending.popleft()
        self._emit(frame_index, stamp_ns, topic, xyz, m, fut.result())

    def _emit(self, frame_index: int, stamp_ns: int, topic: str, xyz: npt.NDArray[np.float32],
              matrix: npt.NDArray[np.float64], result: FrameFeatures) -> None:
        rows = self.rows
        for ob in result.obstacles:
            rows["stamp_ns"].append(stamp_ns)
            rows["frame_index"].append(frame_index)
            rows["topic"].append(topic)
            for name in OBSTACLE_FIELDS:
                rows[name].append(getattr(ob, name))
        if result.target is not None:
            self._target = _TargetFrame(frame_index, stamp_ns, topic, xyz, matrix,
                                        result if result.labels.size else None)
        self.n_frames += 1
        self.n_obstacles += len(result.obstacles)
        if len(rows["stamp_ns"]) >= self.batch_rows:
            self.flush()

    def close(self) -> None:
        """Stop the worker processes (pending frames are dropped)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def flush(self) -> None:
        if self.rows and self.rows["stamp_ns"]:
            self._writer().append("obstacles", {**self.rows, "config_hash": self.key})
            self.rows.clear()

    def _store_target_points(self) -> None:
        """The target's and the ground's points of the last frame with a target, in the robot frame."""
        t = self._target
        if t is None:
            return
        feats = t.features
        if feats is None:  # computed in a worker, which sent no labels back: label the frame here
            from threadpoolctl import threadpool_limits

            with threadpool_limits(1):  # as in the workers, so the labels are theirs
                feats = perceive(t.xyz, t.matrix, self.config.features)
        assert feats.target is not None
        keep = (feats.labels == feats.target) | (feats.labels == LABEL_GROUND)
        pts = np.asarray(t.xyz, dtype=np.float64).reshape(-1, 3)[keep] @ t.matrix[:3, :3].T + t.matrix[:3, 3]
        self._writer().append("target_points", {
            "stamp_ns": t.stamp_ns, "frame_index": t.frame_index, "topic": t.topic,
            "obstacle": feats.target, "x": pts[:, 0].astype(np.float32), "y": pts[:, 1].astype(np.float32),
            "z": pts[:, 2].astype(np.float32), "label": feats.labels[keep], "config_hash": self.key})

    def drain(self) -> None:
        """Collect pending frames, flush and store the target points (all rows are written)."""
        t0 = time.perf_counter()
        while self._pending:
            self._collect()
        self.close()
        self.flush()
        self._store_target_points()
        self.seconds += time.perf_counter() - t0

    @property
    def has_target(self) -> bool:
        """Whether a frame with a target obstacle was seen (its points are stored by :meth:`drain`)."""
        return self._target is not None

    def finish(self, provenance: dict[str, Any]) -> None:
        """:meth:`drain`, then record provenance and commit the features unit."""
        self.drain()
        writer = self._writer()
        assert isinstance(writer, RunWriter), "a part's rows are committed by the run's writer"
        writer.set_provenance(feature_config=dataclasses.asdict(self.config), n_frames=self.n_frames,
                              n_obstacles=self.n_obstacles, **provenance)
        writer.commit()


def _init_worker() -> None:
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


def _warm_up() -> None:
    return None


@dataclass(frozen=True)
class FeatureRunResult:
    """Outcome of recomputing one run's features: ``status`` ``computed``, ``exists`` or ``failed``
    (``message`` says why; nothing is stored for the run)."""

    run_id: str
    status: str
    message: str = ""
    n_frames: int = 0
    n_obstacles: int = 0
    seconds: float = 0.0


FRAMES_PER_TASK = FRAMES_PER_TASK_DEFAULT
"""Default of ``frames_per_task``: a run with more frames is computed by frame batches of about this
many frames when tasks run side by side."""


def compute_features(store_root: Path, config: PerceptionConfig, run_ids: Sequence[str] | None = None, *,
                     force: bool = False,
                     on_result: Callable[[FeatureRunResult], None] | None = None,
                     cluster: str | None = None, jobs: int = 1,
                     frames_per_task: int = FRAMES_PER_TASK) -> list[FeatureRunResult]:
    """(Re)compute the features of stored runs by re-reading their source bags.

    Runs whose features for this config already exist are skipped unless ``force``. A source that
    moved or changed (its size differs from the stored one) is reported, not read. A run whose
    features cannot be computed (an error of :data:`~workbench.app.faults.RUN_FAULTS`, from reading
    its bag or from a feature kernel) is a ``failed`` result and the other runs go on. ``run_ids``
    are names of runs (ids, id prefixes, bag names or paths; see
    :meth:`~workbench.store.Store.resolve_runs`); a name that matches no run or several raises.

    Each run is one task of :func:`~workbench.app.runloop.run_each`: in ``jobs`` worker processes, or
    on the Dask cluster ``cluster``. When tasks run side by side (``jobs > 1`` or a cluster), a run
    with more than ``frames_per_task`` frames (0: never) is computed by frame batches instead
    (:class:`FeatureBatch`: each reads only the chunks of the bag that hold its frames and writes its
    obstacle rows into a part of the run's features unit, which this process merges in frame order
    and commits: the same rows as one task would store). A batch needs the run's transforms as
    ingest stored them (``tf.frames_before``, since tf version 2) and a bag that can be cut by its
    index; other runs are one task.
    """
    store = Store.open(store_root)
    known = store.run_ids()
    wanted = store.resolve_runs(run_ids) if run_ids else known
    names = {r.run_id: r.name for r in store.run_names()}
    work = functools.partial(_features_for_run, store, known=known, config=config, force=force)

    def describe(r: FeatureRunResult | FeatureBatchResult) -> str:
        name = names.get(r.run_id, r.run_id)
        if isinstance(r, FeatureBatchResult):
            return f"{name} frames {r.first}-{r.stop - 1}" + (" failed" if r.error else "")
        return f"{name} {r.status}"

    side_by_side = jobs > 1 or cluster is not None
    with ExitStack() as stack:
        plans: dict[str, _BatchPlan] = {}
        if side_by_side and frames_per_task > 0:
            runs = store.table("runs", wanted).select(["run_id", "source_path", "size_bytes", "n_frames"])
            for row in runs.to_pylist():
                if int(row["n_frames"] or 0) > frames_per_task:
                    plan = _BatchPlan.plan(store, row, config, force, frames_per_task, stack)
                    if plan is not None:
                        plans[plan.run_id] = plan
        items: list[str | FeatureBatch] = []
        for rid in wanted:
            items.extend(plans[rid].tasks() if rid in plans else [rid])
        results: list[FeatureRunResult] = []

        def settled(result: FeatureRunResult | FeatureBatchResult) -> None:
            if isinstance(result, FeatureBatchResult):
                plan = plans[result.run_id]
                if not plan.add(result):
                    return
                result = plan.finish()
            results.append(result)
            if on_result is not None:
                on_result(result)

        run_each(items, functools.partial(_feature_task, whole=work), jobs=jobs, on_result=settled,
                 on_fault=_item_failed, start_method="forkserver", progress="features", describe=describe,
                 cluster=cluster, shared=store.root)
        return results


def _feature_task(item: str | FeatureBatch, whole: Callable[[str], FeatureRunResult]
                  ) -> FeatureRunResult | FeatureBatchResult:
    return features_batch(item) if isinstance(item, FeatureBatch) else whole(item)


def _item_failed(item: str | FeatureBatch, err: BaseException) -> FeatureRunResult | FeatureBatchResult:
    if isinstance(item, FeatureBatch):
        return FeatureBatchResult(item.run_id, item.index, item.first, item.stop, item.directory,
                                  error=fault_reason(err))
    return _failed(item, err)


def _failed(run_id: str, err: BaseException) -> FeatureRunResult:
    return FeatureRunResult(run_id, "failed", fault_reason(err))


def skipped_features(results: Sequence[FeatureRunResult]) -> tuple[SkippedRun, ...]:
    """The runs whose features could not be computed, with the reason."""
    return skipped_from("features", [(r.run_id, r.message) for r in results if r.status == "failed"])


# -- the run's stored transforms --------------------------------------------------------------------

class StoredTransforms:
    """A run's transforms as ingest stored them, each with the number of frames read before it: fed to
    a :class:`FrameSource` frame by frame, they give every frame the transforms ingest's features had
    when they perceived it, whichever frame a task starts at. Rows are added in bulk
    (:meth:`workbench.decode.TransformBuffer.add_columns`), so a batch late in a long run pays little
    for the transforms of the frames before it."""

    _NAMES = ("stamp_ns", "parent_frame", "child_frame", "static")

    def __init__(self, before: npt.NDArray[np.int64], columns: dict[str, Any]) -> None:
        self._before = before
        self._columns = columns
        self._next = 0

    @staticmethod
    def stored(store: Store, run_id: str) -> bool:
        """Whether ``run_id`` was stored with ``tf.frames_before`` (tf table version 2 or later)."""
        tables = store.manifest(run_id).get("tables")
        entry = tables.get("tf") if isinstance(tables, dict) else None
        version = entry.get("table_version") if isinstance(entry, dict) else None
        return isinstance(version, int) and version >= 2

    @classmethod
    def of(cls, store: Store, run_id: str, stop: int | None = None) -> StoredTransforms | None:
        """The stored transforms of ``run_id`` (those read before frame ``stop`` only, when given); None
        when the run was stored before the tf table kept ``frames_before`` (version 1)."""
        if not cls.stored(store, run_id):
            return None
        t = store.table("tf", [run_id])
        if t.column("frames_before").null_count:
            return None
        before = t.column("frames_before").to_numpy().astype(np.int64)
        if before.size and np.any(np.diff(before) < 0):  # not in read order: not as ingest wrote it
            return None
        n = int(np.searchsorted(before, stop - 1, side="right")) if stop is not None else before.size
        t = t.slice(0, n)
        columns: dict[str, Any] = {name: t.column(name).to_pylist() for name in cls._NAMES}
        columns["translations"] = np.column_stack([t.column(c).to_numpy() for c in ("tx", "ty", "tz")])
        columns["rotations"] = np.column_stack([t.column(c).to_numpy() for c in ("qx", "qy", "qz", "qw")])
        return cls(before[:n], columns)

    @classmethod
    def from_transforms(cls, rows: Sequence[tuple[int, Transform]]) -> StoredTransforms:
        """Transforms given as (frames read before it, transform) pairs in read order."""
        columns: dict[str, Any] = {"stamp_ns": [t.stamp_ns for _, t in rows],
                                   "parent_frame": [t.parent_frame for _, t in rows],
                                   "child_frame": [t.child_frame for _, t in rows],
                                   "static": [t.static for _, t in rows],
                                   "translations": np.array([t.translation_m for _, t in rows]),
                                   "rotations": np.array([t.rotation_xyzw for _, t in rows])}
        columns["translations"] = columns["translations"].reshape(-1, 3)
        columns["rotations"] = columns["rotations"].reshape(-1, 4)
        return cls(np.array([b for b, _ in rows], dtype=np.int64), columns)

    def __len__(self) -> int:
        return int(self._before.size)

    def until(self, frame_index: int, source: FrameSource) -> None:
        """Give ``source`` every transform read before frame ``frame_index`` that it lacks."""
        i = int(np.searchsorted(self._before, frame_index, side="right"))
        if i > self._next:
            self._feed(self._next, i, source)
            self._next = i

    def rest(self, source: FrameSource) -> None:
        """Give ``source`` the transforms it lacks, those read after the last frame too (so their
        warnings are the features' as in ingest)."""
        if self._next < len(self):
            self._feed(self._next, len(self), source)
            self._next = len(self)

    def _feed(self, lo: int, hi: int, source: FrameSource) -> None:
        c = self._columns
        source.add_columns(c["stamp_ns"][lo:hi], c["parent_frame"][lo:hi], c["child_frame"][lo:hi],
                           c["static"][lo:hi], c["translations"][lo:hi], c["rotations"][lo:hi])


def _perceive_frames(reader: Any, sink: FeatureSink, frames: Sequence[dict[str, Any]],
                     stored: StoredTransforms | None, chunk_range: ChunkRange | None = None, *,
                     last: bool = True) -> None:
    """The stored ``frames`` read again from ``reader`` into ``sink``; their transforms from ``stored``
    (else from the bag's tf, read on the way), and with ``last`` (the run's last frames) also those
    stored after them."""
    for frame, cloud in read_frames(reader, sink.source, frames, tf=stored is None, chunk_range=chunk_range):
        index = int(frame["frame_index"])
        if stored is not None:
            stored.until(index, sink.source)
        sink.add_cloud(index, int(frame["stamp_ns"]), str(frame["topic"]), cloud)
    if stored is not None and last:
        stored.rest(sink.source)


def _frames_of(store: Store, run_id: str, first: int | None = None, stop: int | None = None
               ) -> list[dict[str, Any]]:
    """The stored frames of ``run_id`` (``first`` to ``stop - 1`` only, when given) in index order:
    read from the run's own file (not through the query views, which see the whole store)."""
    t = store.table("frames", [run_id]).select(["frame_index", "topic", "stamp_ns", "log_time_ns"])
    if first is not None and stop is not None:
        index = t.column("frame_index").to_numpy()
        t = t.filter(pa.array((index >= first) & (index < stop)))
    rows: list[dict[str, Any]] = sorted(t.to_pylist(), key=lambda r: int(r["frame_index"]))
    return rows


# -- one run, one task ------------------------------------------------------------------------------

def _features_for_run(store: Store, run_id: str, *, known: list[str], config: PerceptionConfig,
                      force: bool) -> FeatureRunResult:
    t0 = time.perf_counter()
    if run_id not in known:
        return FeatureRunResult(run_id, "failed", f"no run {run_id!r} in {store.root}")
    if store.has_run(run_id, scope_key=config.key) and not force:
        return FeatureRunResult(run_id, "exists", f"features for config {config.key} already stored")
    [row] = store.table("runs", [run_id]).select(["source_path", "size_bytes"]).to_pylist()
    source = Path(str(row["source_path"]))
    if not source.exists():
        return FeatureRunResult(run_id, "failed", f"{source}: source of run {run_id} not found")
    from workbench.app.provenance import input_files

    if input_files(source).size_bytes != row["size_bytes"]:
        return FeatureRunResult(run_id, "failed", f"{source}: changed since it was ingested (size differs)")
    try:
        stored = StoredTransforms.of(store, run_id)
        frames = _frames_of(store, run_id)
        with open_bag(source) as reader, ExitStack() as stack:
            health = reader.health
            writer_box: list[RunWriter] = []

            def writer() -> RunWriter:
                if not writer_box:
                    w = stack.enter_context(store.begin_run(run_id, scope_key=config.key, force=True))
                    writer_box.append(w)
                return writer_box[0]

            sink = FeatureSink(config, writer, health)
            _perceive_frames(reader, sink, frames, stored)
            sink.finish({"source_path": str(source), "warnings": list(health.warnings)})
            return FeatureRunResult(run_id, "computed", "; ".join(health.warnings), sink.n_frames,
                                    sink.n_obstacles, time.perf_counter() - t0)
    except WorkbenchError as err:
        return FeatureRunResult(run_id, "failed", str(err), seconds=time.perf_counter() - t0)


# -- one run, frame batches -------------------------------------------------------------------------

@dataclass(frozen=True)
class FeatureBatch:
    """The frames ``first`` to ``stop - 1`` of a run, computed into the part directory ``directory`` of
    the run's features unit; only ``chunk_range`` of the bag (the chunks that hold those frames) is read.

    Plain data: it pickles, to run in a worker process or on a cluster worker that sees the store and
    the bag. ``bag_bytes`` is the bag's size when the run was planned, to refuse a bag that changed."""

    run_id: str
    store_root: Path
    source: Path
    bag_bytes: int
    index: int
    count: int
    first: int
    stop: int
    chunk_range: ChunkRange
    directory: Path
    config: PerceptionConfig

    def __str__(self) -> str:
        return f"{self.source} (features of frames {self.first}-{self.stop - 1})"


@dataclass(frozen=True)
class FeatureBatchResult:
    """What one frame batch computed (its rows are in ``directory``), or why it could not (``error``:
    the run's features then fail and nothing is stored for them)."""

    run_id: str
    index: int
    first: int
    stop: int
    directory: Path
    n_frames: int = 0
    n_obstacles: int = 0
    target: bool = False
    warnings: tuple[str, ...] = ()
    seconds: float = 0.0
    error: str = ""


def features_batch(task: FeatureBatch) -> FeatureBatchResult:
    """Compute one frame batch into its part directory; never raises for bad input.

    The frames' transforms are the run's stored ones up to the batch's last frame, fed frame by frame
    as in a whole-run computation; the points of the batch's last frame with a target go to the part's
    ``target_points`` (the merge keeps those of the run's last batch that has one)."""
    t0 = time.perf_counter()

    def result(**values: Any) -> FeatureBatchResult:
        return FeatureBatchResult(task.run_id, task.index, task.first, task.stop, task.directory,
                                  seconds=time.perf_counter() - t0, **values)

    try:
        store = Store.open(task.store_root, readonly=True)
        last = task.index == task.count - 1
        stored = StoredTransforms.of(store, task.run_id, None if last else task.stop)
        if stored is None:
            return result(error=f"run {task.run_id}: its transforms were stored before version 2 of the tf "
                          "table; compute its features in one task")
        frames = _frames_of(store, task.run_id, task.first, task.stop)
        with open_bag(task.source) as reader:
            if reader.summary.size_bytes != task.bag_bytes:
                return result(error=f"{task.source}: changed while its features were computed; try again")
            health = reader.health
            with PartWriter(task.directory, scope="features") as part:
                sink = FeatureSink(task.config, lambda: part, health)
                _perceive_frames(reader, sink, frames, stored, task.chunk_range, last=last)
                sink.drain()
            return result(n_frames=sink.n_frames, n_obstacles=sink.n_obstacles, target=sink.has_target,
                          warnings=tuple(health.warnings))
    except WorkbenchError as err:
        return result(error=one_line(str(err)))
    except OSError as err:
        return result(error=one_line(f"{task.source}: {err.strerror or err}"))


def _batch_bounds(log_times: Sequence[int], frames_per_task: int) -> list[int]:
    """Where the batches of frames (their log times, in frame order) start, and the end: about equal
    batches of at most about ``frames_per_task`` frames, never cut between frames logged at the same
    time (a reader tells those apart only by their order, so they stay in one batch)."""
    n = len(log_times)
    count = -(-n // frames_per_task)
    bounds = [0]
    for i in range(1, count):
        b = max(i * n // count, bounds[-1] + 1)
        while b < n and log_times[b] == log_times[b - 1]:
            b += 1
        if b < n:
            bounds.append(b)
    bounds.append(n)
    return bounds


class _BatchPlan:
    """A run's features computed by frame batches, the coordinator's side: the features unit's writer
    (its lock and staging directory, where the batches write their parts) and the batches' results."""

    def __init__(self, store: Store, run_id: str, config: PerceptionConfig, source: Path, writer: RunWriter,
                 batches: list[FeatureBatch]) -> None:
        self.store, self.run_id, self.config, self.source = store, run_id, config, source
        self.writer, self.batches = writer, batches
        self.results: list[FeatureBatchResult] = []
        self.t0 = time.perf_counter()

    @classmethod
    def plan(cls, store: Store, run: dict[str, Any], config: PerceptionConfig, force: bool,
             frames_per_task: int, stack: ExitStack) -> _BatchPlan | None:
        """The batches of the stored run ``run`` (its ``runs`` row) when it has more than
        ``frames_per_task`` frames, its transforms are stored with ``frames_before`` and its bag can be
        cut by its index; else None (one task then computes the run, or reports why it cannot)."""
        run_id = str(run["run_id"])
        if not force and store.has_run(run_id, scope_key=config.key):
            return None
        if int(run["n_frames"] or 0) <= frames_per_task or not StoredTransforms.stored(store, run_id):
            return None
        source = Path(str(run["source_path"]))
        from workbench.app.provenance import input_files

        try:
            if input_files(source).size_bytes != run["size_bytes"]:
                return None
            table = store.table("frames", [run_id])
            frames = sorted(zip(table.column("frame_index").to_pylist(),
                                table.column("log_time_ns").to_pylist(), strict=True))
            with open_bag(source) as reader:
                ranges = reader.chunk_ranges(1)  # the finest cut: one range per group of overlapping chunks
                damaged = reader.health.damaged
                bag_bytes = int(reader.summary.size_bytes)
            if len(ranges) < 2 or damaged or not frames:
                return None
            with ExitStack() as local:  # the unit's lock and staging are held until the merge
                writer = local.enter_context(store.begin_run(run_id, scope_key=config.key, force=True))
                bounds = _batch_bounds([int(log_ns) for _, log_ns in frames], frames_per_task)
                count = len(bounds) - 1
                batches = []
                for i in range(count):
                    lo, hi = bounds[i], bounds[i + 1]
                    times = [int(log_ns) for _, log_ns in frames[lo:hi]]
                    start, end = min(times), max(times)
                    covering = [r for r in ranges if r.end_ns is not None and r.start_ns is not None
                                and r.end_ns >= start and r.start_ns <= end]
                    if not covering:  # the index does not hold these frames' times: read the run whole
                        return None
                    keys = tuple(k for r in covering for k in (r.keys or ()))
                    chunk_range = ChunkRange(i, count, keys, sum(r.size_bytes for r in covering),
                                             min(r.start_ns for r in covering if r.start_ns is not None),
                                             max(r.end_ns for r in covering if r.end_ns is not None))
                    first, stop = int(frames[lo][0]), int(frames[hi - 1][0]) + 1
                    batches.append(FeatureBatch(run_id, store.root, source, bag_bytes, i, count, first, stop,
                                                chunk_range, writer.part_dir(i), config))
                plan = cls(store, run_id, config, source, writer, batches)
                stack.enter_context(local.pop_all())
                return plan
        except (WorkbenchError, OSError):
            return None

    def tasks(self) -> list[FeatureBatch]:
        return list(self.batches)

    def add(self, result: FeatureBatchResult) -> bool:
        """Take one batch's result; whether every batch is back."""
        self.results.append(result)
        return len(self.results) == len(self.batches)

    def finish(self) -> FeatureRunResult:
        """Merge the batches' parts in frame order and commit the run's features (or drop them all when
        a batch failed)."""
        writer = self.writer
        parts = sorted(self.results, key=lambda r: r.index)
        failed = next((p for p in parts if p.error), None)
        if failed is not None:
            writer.abort()
            return FeatureRunResult(self.run_id, "failed", failed.error,
                                    seconds=time.perf_counter() - self.t0)
        warnings = list(dict.fromkeys(w for p in parts for w in p.warnings))
        n_frames = sum(p.n_frames for p in parts)
        n_obstacles = sum(p.n_obstacles for p in parts)
        try:
            for part in parts:
                writer.append_part(part.directory, tables=("obstacles",))
            last = next((p for p in reversed(parts) if p.target), None)
            if last is not None:
                writer.append_part(last.directory, tables=("target_points",))
            writer.set_provenance(feature_config=dataclasses.asdict(self.config), n_frames=n_frames,
                                  n_obstacles=n_obstacles, source_path=str(self.source), warnings=warnings)
            writer.commit()
        except StoreError as err:  # the merge could not be written (a full disk): this run's failure
            writer.abort()
            return FeatureRunResult(self.run_id, "failed", one_line(str(err)),
                                    seconds=time.perf_counter() - self.t0)
        return FeatureRunResult(self.run_id, "computed", "; ".join(warnings), n_frames, n_obstacles,
                                time.perf_counter() - self.t0)
