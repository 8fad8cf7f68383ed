"""Perception inside ingest and ``workbench features``: clouds -> robot frame -> obstacles table.

Only the app knows how a cloud reaches the features: each decoded cloud is carried into the
gravity-aligned robot frame (``base_link`` by default) through the bag's own tf when it connects the
two frames, else through a configured fixed camera extrinsic, and handed to the pure
:func:`workbench.features.compute_frame_features`. Rows go to the ``obstacles`` table of the store's
features scope, keyed by the hash of the feature config, so several configs coexist.
"""

from __future__ import annotations

import dataclasses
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

from workbench.app.faults import RUN_FAULTS, SkippedRun, fault_reason, skipped_from
from workbench.core import DecodeError, Interval, WorkbenchError, config_hash, load_config, validate_dataclass
from workbench.decode import MessageTypes, PointCloud, TransformBuffer, decode_pointcloud2, decode_tf
from workbench.features import FeatureConfig, FrameFeatures, compute_frame_features, load_compiled_kernels
from workbench.io import Health, open_bag
from workbench.store import RunWriter, Store

__all__ = [
    "FeatureRunResult",
    "FeatureSink",
    "FramesConfig",
    "PerceptionConfig",
    "compute_features",
    "load_perception_config",
    "skipped_features",
]

OBSTACLE_FIELDS = ("obstacle", "is_target", "cx", "cy", "cz", "dx", "dy", "dz", "volume_m3", "shape_rms",
                   "shape_score", "n_points", "n_surface", "nx", "ny", "nz", "theta_rad", "slope_rad", "g",
                   "vpp_class")


@dataclass(frozen=True)
class FramesConfig:
    """How clouds reach the robot frame (x forward, y left, z up; metres, radians).

    ``robot_frame`` is looked up in the bag's tf. When the tf does not connect the cloud's frame to it,
    the cloud is taken to be in a front stereo camera's ROS optical frame (x right, y down, z forward)
    mounted at ``camera_xyz_m`` in the robot frame and pitched down by ``camera_pitch_rad``.
    """

    robot_frame: str = "base_link"
    camera_xyz_m: tuple[float, float, float] = (0.3, 0.0, 0.5)
    camera_pitch_rad: float = 0.0

    def __post_init__(self) -> None:
        validate_dataclass(self, {"camera_pitch_rad": Interval(float, -1.6, 1.6)})

    def fallback_matrix(self) -> npt.NDArray[np.float64]:
        """4x4 matrix taking optical-frame points into the robot frame."""
        # optical (x right, y down, z forward) -> level camera body (x forward, y left, z up)
        r_opt = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
        c, s = np.cos(self.camera_pitch_rad), np.sin(self.camera_pitch_rad)
        r_pitch = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # positive pitch looks down
        out = np.eye(4)
        out[:3, :3] = r_pitch @ r_opt
        out[:3, 3] = self.camera_xyz_m
        return out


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


class FeatureSink:
    """Computes the features of each cloud handed to it and streams obstacle rows to the store.

    ``writer`` opens the features-scope writer on first use (so the run id can still be pending).
    """

    def __init__(self, config: PerceptionConfig, writer: Callable[[], RunWriter], health: Health,
                 batch_rows: int = 4096, workers: int = 0) -> None:
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None
        self._pending: deque[tuple[int, int, str, Future[FrameFeatures]]] = deque()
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
        self.tf = TransformBuffer()
        self.rows: dict[str, list[Any]] = defaultdict(list)
        self.n_frames = 0
        self.n_obstacles = 0
        self.seconds = 0.0
        self._fallback = config.frames.fallback_matrix()
        self._warned: set[str] = set()

    def add_transforms(self, transforms: Sequence[Any]) -> None:
        for t in transforms:
            try:
                self.tf.add(t)
            except DecodeError as err:
                self.health.warn(f"tf {t.parent_frame} -> {t.child_frame} ignored: {err}")

    def robot_matrix(self, frame_id: str, stamp_ns: int) -> npt.NDArray[np.float64]:
        robot = self.config.frames.robot_frame
        if frame_id:
            try:
                return self.tf.lookup(robot, frame_id, stamp_ns)
            except DecodeError:
                pass
        if frame_id not in self._warned:
            self._warned.add(frame_id)
            self.health.warn(f"no tf from {frame_id or '(empty frame id)'} to {robot}: used the configured "
                             "front-camera extrinsic")
        return self._fallback

    def add_cloud(self, frame_index: int, stamp_ns: int, topic: str, cloud: PointCloud) -> None:
        t0 = time.perf_counter()
        m = self.robot_matrix(cloud.frame_id, stamp_ns)
        if self._pool is not None:
            fut = self._pool.submit(_frame_job, cloud.xyz, m, self.config.features)
            self._pending.append((frame_index, stamp_ns, topic, fut))
            while len(self._pending) > 2 * self.workers:
                self._collect()
        else:
            self._emit(frame_index, stamp_ns, topic, _frame_job(cloud.xyz, m, self.config.features))
        self.seconds += time.perf_counter() - t0

    def _collect(self) -> None:
        frame_index, stamp_ns, topic, fut = self._pending.popleft()
        self._emit(frame_index, stamp_ns, topic, fut.result())

    def _emit(self, frame_index: int, stamp_ns: int, topic: str, result: FrameFeatures) -> None:
        rows = self.rows
        for ob in result.obstacles:
            rows["stamp_ns"].append(stamp_ns)
            rows["frame_index"].append(frame_index)
            rows["topic"].append(topic)
            for name in OBSTACLE_FIELDS:
                rows[name].append(getattr(ob, name))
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

    def finish(self, provenance: dict[str, Any]) -> None:
        """Collect pending frames, flush, record provenance and commit the features unit."""
        t0 = time.perf_counter()
        while self._pending:
            self._collect()
        self.seconds += time.perf_counter() - t0
        self.close()
        self.flush()
        writer = self._writer()
        writer.set_provenance(feature_config=dataclasses.asdict(self.config), n_frames=self.n_frames,
                              n_obstacles=self.n_obstacles, **provenance)
        writer.commit()


def _init_worker() -> None:
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


def _warm_up() -> None:
    return None


def _frame_job(xyz: npt.NDArray[np.float32], matrix: npt.NDArray[np.float64],
               config: FeatureConfig) -> FrameFeatures:
    """Features of one cloud given in its own frame and the matrix into the robot frame (applied in
    the crop's pass, no transformed copy). The per-point labels are dropped: the sink stores
    obstacle rows, and the labels were a third of what a worker sent back."""
    origin = (float(matrix[0, 3]), float(matrix[1, 3]), float(matrix[2, 3]))
    feats = compute_frame_features(xyz, config, transform=matrix, sensor_origin=origin)
    return dataclasses.replace(feats, labels=_NO_LABELS)


_NO_LABELS = np.zeros(0, dtype=np.int32)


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
                     on_result: Callable[[FeatureRunResult], None] | None = None) -> list[FeatureRunResult]:
    """(Re)compute the features of stored runs by re-reading their source bags.

    Runs whose features for this config already exist are skipped unless ``force``. A source that
    moved or changed (its size differs from the stored one) is reported, not read. A run whose
    features cannot be computed (an error of :data:`~workbench.app.faults.RUN_FAULTS`, from reading
    its bag or from a feature kernel) is a ``failed`` result and the other runs go on.
    """
    store = Store.open(store_root)
    known = store.run_ids()
    wanted = list(run_ids) if run_ids else known
    results = []
    for run_id in wanted:
        t0 = time.perf_counter()
        try:
            res = _features_for_run(store, run_id, known, config, force)
        except RUN_FAULTS as err:
            res = FeatureRunResult(run_id, "failed", fault_reason(err), seconds=time.perf_counter() - t0)
        results.append(res)
        if on_result is not None:
            on_result(res)
    return results


def skipped_features(results: Sequence[FeatureRunResult]) -> tuple[SkippedRun, ...]:
    """The runs whose features could not be computed, with the reason."""
    return skipped_from("features", [(r.run_id, r.message) for r in results if r.status == "failed"])


def _features_for_run(store: Store, run_id: str, known: list[str], config: PerceptionConfig,
                      force: bool) -> FeatureRunResult:
    t0 = time.perf_counter()
    if run_id not in known:
        return FeatureRunResult(run_id, "failed", f"no run {run_id!r} in {store.root}")
    if store.has_run(run_id, scope_key=config.key) and not force:
        return FeatureRunResult(run_id, "exists", f"features for config {config.key} already stored")
    [row] = store.query(f"SELECT source_path, size_bytes FROM runs WHERE run_id = '{run_id}'").to_pylist()
    source = Path(str(row["source_path"]))
    if not source.exists():
        return FeatureRunResult(run_id, "failed", f"{source}: source of run {run_id} not found")
    from workbench.app.provenance import input_files

    if input_files(source).size_bytes != row["size_bytes"]:
        return FeatureRunResult(run_id, "failed", f"{source}: changed since it was ingested (size differs)")
    try:
        with open_bag(source) as reader, ExitStack() as stack:
            health = reader.health
            types = MessageTypes(reader.connections)
            writer_box: list[RunWriter] = []

            def writer() -> RunWriter:
                if not writer_box:
                    w = stack.enter_context(store.begin_run(run_id, scope_key=config.key, force=True))
                    writer_box.append(w)
                return writer_box[0]

            sink = FeatureSink(config, writer, health)
            frames = store.query(f"SELECT frame_index, topic, stamp_ns, log_time_ns FROM frames "
                                 f"WHERE run_id = '{run_id}' ORDER BY frame_index").to_pylist()
            by_log = {(f["topic"], f["log_time_ns"]): f for f in frames}
            topics = {f["topic"] for f in frames}
            clouds = {c.id for c in reader.connections
                      if c.msgtype == "sensor_msgs/msg/PointCloud2" and c.topic in topics}
            tfs = {c.id for c in reader.connections
                   if c.msgtype in ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")}
            wanted = [c for c in reader.connections if c.id in clouds | tfs]
            for msg in reader.messages(wanted):
                try:
                    if msg.connection.id in tfs:
                        sink.add_transforms(decode_tf(msg, types))
                        continue
                    frame = by_log.get((msg.connection.topic, msg.log_time_ns))
                    if frame is None:
                        continue  # not a stored frame (it did not decode at ingest)
                    cloud = decode_pointcloud2(msg, types, extra_fields=False)
                except DecodeError:
                    continue
                sink.add_cloud(int(frame["frame_index"]), int(frame["stamp_ns"]), msg.connection.topic, cloud)
            sink.finish({"source_path": str(source), "warnings": list(health.warnings)})
            return FeatureRunResult(run_id, "computed", "; ".join(health.warnings), sink.n_frames,
                                    sink.n_obstacles, time.perf_counter() - t0)
    except WorkbenchError as err:
        return FeatureRunResult(run_id, "failed", str(err), seconds=time.perf_counter() - t0)
