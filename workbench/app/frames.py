"""The one path of a perceived frame: bag -> decoder registry -> tf -> robot frame -> features.

Ingest (clouds as they are read), ``workbench features`` (clouds read again from the source bag) and
the stored target points that replay builds its cloud twin from all go through this module:

- :class:`FrameSource` holds the run's tf buffer and the configured fallback extrinsic, and gives
  the matrix that carries a cloud into the gravity-aligned robot frame (``base_link`` by default);
- :func:`perceive` runs the pure :func:`workbench.features.compute_frame_features` on one cloud
  given in its own frame and that matrix;
- :func:`read_frames` re-reads the stored frames' clouds (and the tf) from a bag, dispatching on
  message types through :func:`workbench.decode.message_kind` only.
"""

from __future__ import annotations

import dataclasses
from collections import deque
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from workbench.core import DecodeError, Interval, validate_dataclass
from workbench.decode import MessageTypes, PointCloud, Transform, TransformBuffer, message_kind
from workbench.features import FeatureConfig, FrameFeatures, compute_frame_features
from workbench.io import ChunkRange, Connection, Health
from workbench.store import Store

__all__ = ["FrameSource", "FramesConfig", "TargetPoints", "load_target_points", "perceive", "read_frames",
           "transform_buffer"]

FloatArray = npt.NDArray[np.float64]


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

    def fallback_matrix(self) -> FloatArray:
        """4x4 matrix taking optical-frame points into the robot frame."""
        # optical (x right, y down, z forward) -> level camera body (x forward, y left, z up)
        r_opt = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
        c, s = np.cos(self.camera_pitch_rad), np.sin(self.camera_pitch_rad)
        r_pitch = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # positive pitch looks down
        out = np.eye(4)
        out[:3, :3] = r_pitch @ r_opt
        out[:3, 3] = self.camera_xyz_m
        return out


class FrameSource:
    """A run's transforms and the configured fallback: the matrix into the robot frame of each cloud.

    Transforms that cannot go into the buffer, and a cloud frame the tf does not connect to the robot
    frame (the fallback extrinsic is used, once warned per frame id), are warnings in ``health``.
    """

    def __init__(self, frames: FramesConfig, health: Health) -> None:
        self.frames = frames
        self.health = health
        self.tf = TransformBuffer()
        self._fallback = frames.fallback_matrix()
        self._warned: set[str] = set()

    def add_transforms(self, transforms: Iterable[Transform]) -> None:
        """Add decoded tf records; a bad one is a health warning and is left out."""
        for t in transforms:
            try:
                self.tf.add(t)
            except DecodeError as err:
                self.health.warn(f"tf {t.parent_frame} -> {t.child_frame} ignored: {err}")

    def add_columns(self, stamps: Sequence[int], parents: Sequence[str], children: Sequence[str],
                    static: Sequence[bool], translations: npt.ArrayLike, rotations: npt.ArrayLike) -> None:
        """:meth:`add_transforms` of transforms given as columns (stored tf rows), in row order."""
        for _, t, err in self.tf.add_columns(stamps, parents, children, static, translations, rotations):
            self.health.warn(f"tf {t.parent_frame} -> {t.child_frame} ignored: {err}")

    def robot_matrix(self, frame_id: str, stamp_ns: int) -> FloatArray:
        """4x4 matrix taking points of ``frame_id`` at ``stamp_ns`` into the robot frame."""
        robot = self.frames.robot_frame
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


def perceive(xyz: npt.NDArray[np.float32], matrix: FloatArray, config: FeatureConfig, *,
             labels: bool = True) -> FrameFeatures:
    """Features of one cloud (N, 3) given in its own frame and the matrix into the robot frame (applied
    in the crop's pass, no transformed copy; the sensor sits at the matrix's origin). Without
    ``labels`` the per-point labels are dropped (a pool worker sends back a third less)."""
    origin = (float(matrix[0, 3]), float(matrix[1, 3]), float(matrix[2, 3]))
    feats = compute_frame_features(xyz, config, transform=matrix, sensor_origin=origin)
    return feats if labels else dataclasses.replace(feats, labels=_NO_LABELS)


_NO_LABELS = np.zeros(0, dtype=np.int32)


def read_frames(reader: Any, source: FrameSource, frames: Sequence[Mapping[str, Any]], *, tf: bool = True,
                chunk_range: ChunkRange | None = None) -> Iterator[tuple[Mapping[str, Any], PointCloud]]:
    """The clouds of the stored ``frames`` (rows with ``topic`` and ``log_time_ns``) read again from an
    open bag ``reader``, in log-time order, each with its frame row; with ``tf`` the bag's tf goes
    into ``source`` on the way (without, the caller gives ``source`` the run's stored transforms).
    Only ``chunk_range`` of the bag is read when given. A message that no longer decodes is left out
    (it did not decode at ingest either). Frames of one topic logged at the same time are told apart
    by their order: the first such message that decodes is the first of those frames."""
    by_log: dict[tuple[str, int], deque[Mapping[str, Any]]] = {}
    for f in sorted(frames, key=lambda f: int(f["frame_index"])):
        by_log.setdefault((f["topic"], f["log_time_ns"]), deque()).append(f)
    topics = {f["topic"] for f in frames}
    connections: tuple[Connection, ...] = reader.connections
    types = MessageTypes(connections)
    kinds = {c.id: kind for c in connections if (kind := message_kind(c.msgtype)) is not None
             and ((tf and kind.kind == "tf") or (kind.kind == "cloud" and c.topic in topics))}
    if not kinds:
        return
    for msg in reader.messages([c for c in connections if c.id in kinds], chunk_range=chunk_range):
        kind = kinds[msg.connection.id]
        try:
            if kind.kind == "tf":
                source.add_transforms(kind.decode(msg, types))  # type: ignore[arg-type]
                continue
            waiting = by_log.get((msg.connection.topic, msg.log_time_ns))
            if not waiting:
                continue  # not a stored frame (it did not decode at ingest)
            cloud = kind.decode_geometry(msg, types)
        except DecodeError:
            continue
        assert isinstance(cloud, PointCloud)
        yield waiting.popleft(), cloud


def transform_buffer(rows: Iterable[Mapping[str, Any]]) -> TransformBuffer:
    """A tf buffer of stored ``tf`` table rows (bad transforms left out)."""
    buf = TransformBuffer()
    for r in rows:
        try:
            buf.add(Transform(stamp_ns=int(r["stamp_ns"]), parent_frame=str(r["parent_frame"]),
                              child_frame=str(r["child_frame"]),
                              translation_m=(float(r["tx"]), float(r["ty"]), float(r["tz"])),
                              rotation_xyzw=(float(r["qx"]), float(r["qy"]), float(r["qz"]), float(r["qw"])),
                              static=bool(r["static"])))
        except DecodeError:
            continue
    return buf


@dataclass(frozen=True)
class TargetPoints:
    """What perception found in a run's last frame with a target obstacle (the ``target_points``
    table): ``points_m`` (n, 3) in the robot frame, ``labels`` (n,) the target's obstacle index or
    -1 (ground), and which frame it was."""

    frame_index: int
    stamp_ns: int
    topic: str
    target: int
    points_m: FloatArray
    labels: npt.NDArray[np.int32]

    def carried(self, tf: TransformBuffer, robot_frame: str, to_ns: int) -> FloatArray:
        """The points in the robot frame at ``to_ns`` (the base may have moved since the frame was
        taken: through ``odom`` or ``map`` when the tf knows the base there at both times)."""
        pts = self.points_m
        for world in ("odom", "map"):
            if (tf.can_transform(world, robot_frame, self.stamp_ns)
                    and tf.can_transform(world, robot_frame, to_ns)):
                move = np.linalg.inv(tf.lookup(world, robot_frame, to_ns)) @ tf.lookup(
                    world, robot_frame, self.stamp_ns)
                return np.asarray(pts @ move[:3, :3].T + move[:3, 3], dtype=np.float64)
        return pts


def load_target_points(store: Store, run_id: str, config_key: str) -> TargetPoints | None:
    """The stored target points of ``run_id`` under the feature config ``config_key``; None when the
    run's features hold none (no frame had a target, or features stored before this table existed)."""
    tables = store.manifest(run_id, config_key).get("tables") if store.has_run(run_id, config_key) else None
    if not isinstance(tables, dict) or "target_points" not in tables:
        return None
    t = store.table("target_points", [run_id], scope_key=config_key)
    if t.num_rows == 0:
        return None
    pts = np.column_stack([t.column(c).to_numpy().astype(np.float64) for c in ("x", "y", "z")])
    return TargetPoints(int(t.column("frame_index")[0].as_py()), int(t.column("stamp_ns")[0].as_py()),
                        str(t.column("topic")[0].as_py()), int(t.column("obstacle")[0].as_py()), pts,
                        t.column("label").to_numpy().astype(np.int32))
