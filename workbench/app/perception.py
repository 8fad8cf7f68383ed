"""Perception inside ingest and ``workbench features``: clouds -> robot frame -> obstacles table.

A cloud reaches the features through :mod:`workbench.app.frames` (the one frame source): carried into
the gravity-aligned robot frame (``base_link`` by default) through the bag's own tf when it connects
the two frames, else through a configured fixed camera extrinsic, and handed to the pure
:func:`workbench.features.compute_frame_features`. Rows go to the ``obstacles`` table of the store's
features scope, keyed by the hash of the feature config, so several configs coexist; the points of
the last frame with a target obstacle go to ``target_points`` (what replay builds its twin from).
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

from workbench.app.faults import SkippedRun, fault_reason, skipped_from
from workbench.app.frames import FramesConfig, FrameSource, perceive, read_frames
from workbench.app.runloop import run_each
from workbench.core import WorkbenchError, config_hash, load_config
from workbench.decode import PointCloud, Transform
from workbench.features import LABEL_GROUND, FeatureConfig, FrameFeatures, load_compiled_kernels
from workbench.io import Health, open_bag
from workbench.store import TABLES, RunWriter, Store, sql_string

__all__ = [
    "OBSTACLE_FIELDS",
    "FeatureRunResult",
    "FeatureSink",
    "FramesConfig",
    "PerceptionConfig",
    "compute_features",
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

    def __init__(self, config: PerceptionConfig, writer: Callable[[], RunWriter], health: Health,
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

    def finish(self, provenance: dict[str, Any]) -> None:
        """Collect pending frames, flush, store the target points, record provenance and commit the
        features unit."""
        t0 = time.perf_counter()
        while self._pending:
            self._collect()
        self.close()
        self.flush()
        self._store_target_points()
        self.seconds += time.perf_counter() - t0
        writer = self._writer()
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


def compute_features(store_root: Path, config: PerceptionConfig, run_ids: Sequence[str] | None = None, *,
                     force: bool = False,
                     on_result: Callable[[FeatureRunResult], None] | None = None,
                     cluster: str | None = None) -> list[FeatureRunResult]:
    """(Re)compute the features of stored runs by re-reading their source bags.

    Runs whose features for this config already exist are skipped unless ``force``. A source that
    moved or changed (its size differs from the stored one) is reported, not read. A run whose
    features cannot be computed (an error of :data:`~workbench.app.faults.RUN_FAULTS`, from reading
    its bag or from a feature kernel) is a ``failed`` result and the other runs go on. ``run_ids``
    are names of runs (ids, id prefixes, bag names or paths; see
    :meth:`~workbench.store.Store.resolve_runs`); a name that matches no run or several raises.
    With ``cluster`` each run is a task of that Dask cluster (:func:`~workbench.app.runloop.run_each`).
    """
    store = Store.open(store_root)
    known = store.run_ids()
    wanted = store.resolve_runs(run_ids) if run_ids else known
    names = {r.run_id: r.name for r in store.run_names()}
    work = functools.partial(_features_for_run, store, known=known, config=config, force=force)
    return run_each(wanted, work, on_result=on_result, on_fault=_failed, progress="features",
                    describe=lambda r: f"{names.get(r.run_id, r.run_id)} {r.status}", cluster=cluster,
                    shared=store.root)


def _failed(run_id: str, err: BaseException) -> FeatureRunResult:
    return FeatureRunResult(run_id, "failed", fault_reason(err))


def skipped_features(results: Sequence[FeatureRunResult]) -> tuple[SkippedRun, ...]:
    """The runs whose features could not be computed, with the reason."""
    return skipped_from("features", [(r.run_id, r.message) for r in results if r.status == "failed"])


def _features_for_run(store: Store, run_id: str, *, known: list[str], config: PerceptionConfig,
                      force: bool) -> FeatureRunResult:
    t0 = time.perf_counter()
    if run_id not in known:
        return FeatureRunResult(run_id, "failed", f"no run {run_id!r} in {store.root}")
    if store.has_run(run_id, scope_key=config.key) and not force:
        return FeatureRunResult(run_id, "exists", f"features for config {config.key} already stored")
    rid = sql_string(run_id)
    [row] = store.query(f"SELECT source_path, size_bytes FROM runs WHERE run_id = {rid}").to_pylist()
    source = Path(str(row["source_path"]))
    if not source.exists():
        return FeatureRunResult(run_id, "failed", f"{source}: source of run {run_id} not found")
    from workbench.app.provenance import input_files

    if input_files(source).size_bytes != row["size_bytes"]:
        return FeatureRunResult(run_id, "failed", f"{source}: changed since it was ingested (size differs)")
    try:
        with open_bag(source) as reader, ExitStack() as stack:
            health = reader.health
            writer_box: list[RunWriter] = []

            def writer() -> RunWriter:
                if not writer_box:
                    w = stack.enter_context(store.begin_run(run_id, scope_key=config.key, force=True))
                    writer_box.append(w)
                return writer_box[0]

            sink = FeatureSink(config, writer, health)
            frames = store.query(f"SELECT frame_index, topic, stamp_ns, log_time_ns FROM frames "
                                 f"WHERE run_id = {rid} ORDER BY frame_index").to_pylist()
            for frame, cloud in read_frames(reader, sink.source, frames):
                sink.add_cloud(int(frame["frame_index"]), int(frame["stamp_ns"]), str(frame["topic"]), cloud)
            sink.finish({"source_path": str(source), "warnings": list(health.warnings)})
            return FeatureRunResult(run_id, "computed", "; ".join(health.warnings), sink.n_frames,
                                    sink.n_obstacles, time.perf_counter() - t0)
    except WorkbenchError as err:
        return FeatureRunResult(run_id, "failed", str(err), seconds=time.perf_counter() - t0)
