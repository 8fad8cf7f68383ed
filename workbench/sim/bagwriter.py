"""Write a simulated experiment as a real bag through the real writer libraries.

Formats (one writer each, picked from a mapping): ``ros1`` (rosbags.rosbag1.Writer, ``<name>.bag``),
``ros2-sqlite3`` and ``ros2-mcap`` (rosbags.rosbag2.Writer, a directory ``<name>/`` holding
``metadata.yaml`` and ``<name>.db3`` / ``<name>.mcap``), ``mcap`` (the mcap library's writer,
``<name>.mcap``, profile ``ros2``, schemas ``ros2msg``, payloads CDR, zstd chunks).

Topics:

==========================  ===============================  ==========================================
topic                       type                             content
==========================  ===============================  ==========================================
``/camera/points``          sensor_msgs/msg/PointCloud2      organised H x W, fields x y z rgb (float32,
                                                             rgb packed 0x00RRGGBB), optical frame,
                                                             NaN where no return, during the approach
``/ft_sensor/wrench``       geometry_msgs/msg/WrenchStamped  500 Hz over the whole run, frame
                                                             ``ft_sensor``, bias + noise, header stamps
                                                             shifted by the sensor's clock offset
``/tf``                     tf2_msgs/msg/TFMessage           odom -> base_link, base_link -> ft_sensor
``/tf_static``              tf2_msgs/msg/TFMessage           base_link -> camera_optical_frame (latched)
``/arm/ee_pose``            geometry_msgs/msg/PoseStamped    the tool in base_link during the push
==========================  ===============================  ==========================================

The ground truth goes to a sidecar ``<name>.truth.json`` beside the bag and, where the format has a
place for it, into the bag: rosbag2 ``custom_data`` key ``workbench.truth`` (metadata.yaml, and the
MCAP storage's ``rosbag2`` metadata record), and a plain MCAP metadata record ``workbench.truth``
(key ``json`` plus the headline keys as strings). ROS 1 bags have no such place: sidecar only.

Same result, same bytes: every time stamp comes from the simulation clock, messages are written in
a fixed order, JSON keys are sorted.
"""

from __future__ import annotations

import functools
import json
import shutil
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from workbench.core import SimError, require
from workbench.decode import Transform
from workbench.sim.experiment import ExperimentResult
from workbench.store import write_text_atomic

__all__ = [
    "BAG_FORMATS",
    "TOPIC_CLOUD",
    "TOPIC_EE_POSE",
    "TOPIC_TF",
    "TOPIC_TF_STATIC",
    "TOPIC_WRENCH",
    "TRUTH_KEY",
    "BagFormatName",
    "bag_path",
    "truth_json",
    "truth_path",
    "write_experiment",
]

BagFormatName = Literal["ros1", "ros2-sqlite3", "ros2-mcap", "mcap"]
BAG_FORMATS: tuple[BagFormatName, ...] = ("ros1", "ros2-sqlite3", "ros2-mcap", "mcap")

TOPIC_CLOUD = "/camera/points"
TOPIC_WRENCH = "/ft_sensor/wrench"
TOPIC_TF = "/tf"
TOPIC_TF_STATIC = "/tf_static"
TOPIC_EE_POSE = "/arm/ee_pose"
TRUTH_KEY = "workbench.truth"

_TYPES = {
    TOPIC_TF_STATIC: "tf2_msgs/msg/TFMessage",
    TOPIC_TF: "tf2_msgs/msg/TFMessage",
    TOPIC_CLOUD: "sensor_msgs/msg/PointCloud2",
    TOPIC_WRENCH: "geometry_msgs/msg/WrenchStamped",
    TOPIC_EE_POSE: "geometry_msgs/msg/PoseStamped",
}
_TOPIC_ORDER = list(_TYPES)
_HEADLINE = ("rock", "mass_kg", "mu", "slope_rad", "terrain", "force_limit_n", "moved", "displacement_m",
             "seed", "run", "name")


def bag_path(out_dir: Path, name: str, fmt: BagFormatName) -> Path:
    """Where :func:`write_experiment` puts the bag: ``<name>.bag``, ``<name>/`` or ``<name>.mcap``."""
    return {"ros1": out_dir / f"{name}.bag", "ros2-sqlite3": out_dir / name, "ros2-mcap": out_dir / name,
            "mcap": out_dir / f"{name}.mcap"}[fmt]


def truth_path(out_dir: Path, name: str) -> Path:
    """The sidecar: ``<out_dir>/<name>.truth.json``."""
    return out_dir / f"{name}.truth.json"


def truth_json(truth: Any) -> str:
    """Canonical JSON of a truth record (sorted keys, two-space indent, trailing newline)."""
    return json.dumps(truth, sort_keys=True, indent=2, allow_nan=False) + "\n"


@dataclass(frozen=True)
class _Message:
    log_time_ns: int
    topic: str
    msg: Any


class _Builder:
    """Builds typed messages from one rosbags typestore (ROS 1 headers carry ``seq``)."""

    def __init__(self, store: Any, ros1: bool) -> None:
        self.store = store
        self.t = store.types
        self.ros1 = ros1

    def time(self, ns: int) -> Any:
        sec, nsec = divmod(int(ns), 1_000_000_000)
        return self.t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)

    def header(self, ns: int, frame: str, seq: int) -> Any:
        hdr = self.t["std_msgs/msg/Header"]
        if self.ros1:
            return hdr(seq=seq, stamp=self.time(ns), frame_id=frame)
        return hdr(stamp=self.time(ns), frame_id=frame)

    def vector(self, v: tuple[float, float, float] | np.ndarray) -> Any:
        return self.t["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def quaternion(self, q: tuple[float, float, float, float]) -> Any:
        quat = self.t["geometry_msgs/msg/Quaternion"]
        return quat(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))

    def tf_message(self, transforms: list[Transform], seq: int) -> Any:
        items = [
            self.t["geometry_msgs/msg/TransformStamped"](
                header=self.header(tr.stamp_ns, tr.parent_frame, seq), child_frame_id=tr.child_frame,
                transform=self.t["geometry_msgs/msg/Transform"](
                    translation=self.vector(tr.translation_m), rotation=self.quaternion(tr.rotation_xyzw)))
            for tr in transforms
        ]
        return self.t["tf2_msgs/msg/TFMessage"](transforms=items)

    def cloud(self, stamp_ns: int, frame: str, xyz: np.ndarray, rgb: np.ndarray, seq: int) -> Any:
        h, w = xyz.shape[:2]
        packed = np.empty((h * w, 4), dtype=np.float32)
        packed[:, :3] = xyz.reshape(-1, 3)
        rgb32 = rgb.reshape(-1, 3).astype(np.uint32)
        packed[:, 3] = ((rgb32[:, 0] << 16) | (rgb32[:, 1] << 8) | rgb32[:, 2]).view(np.float32)
        field_t = self.t["sensor_msgs/msg/PointField"]
        fields = [field_t(name=n, offset=4 * i, datatype=7, count=1)
                  for i, n in enumerate(("x", "y", "z", "rgb"))]
        return self.t["sensor_msgs/msg/PointCloud2"](
            header=self.header(stamp_ns, frame, seq), height=h, width=w, fields=fields, is_bigendian=False,
            point_step=16, row_step=16 * w, data=packed.view(np.uint8).ravel(), is_dense=False)

    def wrench(self, stamp_ns: int, frame: str, force: np.ndarray, torque: np.ndarray, seq: int) -> Any:
        return self.t["geometry_msgs/msg/WrenchStamped"](
            header=self.header(stamp_ns, frame, seq),
            wrench=self.t["geometry_msgs/msg/Wrench"](force=self.vector(force), torque=self.vector(torque)))

    def pose(self, stamp_ns: int, frame: str, position: tuple[float, float, float],
             orientation: tuple[float, float, float, float], seq: int) -> Any:
        p = self.t["geometry_msgs/msg/Point"](x=position[0], y=position[1], z=position[2])
        return self.t["geometry_msgs/msg/PoseStamped"](
            header=self.header(stamp_ns, frame, seq),
            pose=self.t["geometry_msgs/msg/Pose"](position=p, orientation=self.quaternion(orientation)))

    def serialize(self, msg: Any, msgtype: str) -> bytes:
        if self.ros1:
            return bytes(self.store.serialize_ros1(msg, msgtype))
        return bytes(self.store.serialize_cdr(msg, msgtype))


def _messages(result: ExperimentResult, b: _Builder) -> Iterator[_Message]:
    """Every message of the run, in the order they are written (time, then topic order, then seq)."""
    out: list[tuple[int, int, int, _Message]] = []

    def add(t_ns: int, topic: str, seq: int, msg: Any) -> None:
        out.append((int(t_ns), _TOPIC_ORDER.index(topic), seq, _Message(int(t_ns), topic, msg)))

    add(result.start_ns, TOPIC_TF_STATIC, 0, b.tf_message(list(result.tf_static), 0))
    by_stamp: dict[int, list[Transform]] = {}
    for tr in result.tf:
        by_stamp.setdefault(tr.stamp_ns, []).append(tr)
    for seq, (stamp, group) in enumerate(sorted(by_stamp.items())):
        add(stamp, TOPIC_TF, seq, b.tf_message(group, seq))
    for seq, frame in enumerate(result.clouds):
        add(frame.stamp_ns, TOPIC_CLOUD, seq,
            b.cloud(frame.stamp_ns, result.cloud_frame_id, frame.xyz_m, frame.rgb, seq))
    w = result.wrench
    for seq in range(w.log_time_ns.size):
        add(int(w.log_time_ns[seq]), TOPIC_WRENCH, seq,
            b.wrench(int(w.stamp_ns[seq]), w.frame_id, w.force_n[seq], w.torque_nm[seq], seq))
    for seq, pose in enumerate(result.ee_poses):
        add(pose.header_stamp_ns, TOPIC_EE_POSE, seq,
            b.pose(pose.header_stamp_ns, pose.frame_id, pose.position_m, pose.orientation_xyzw, seq))
    out.sort(key=lambda item: item[:3])
    for item in out:
        yield item[3]


@functools.lru_cache(maxsize=2)
def _typestore(ros1: bool) -> Any:
    typesys = require("rosbags.typesys", "writing simulated bags")
    store = typesys.get_typestore(typesys.Stores.ROS1_NOETIC if ros1 else typesys.Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in store.types:
        # rosbags' Noetic store lacks tf2_msgs; this definition has the official md5 94810edd...
        store.register(typesys.get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                                  "tf2_msgs/msg/TFMessage"))
    return store


def _write_ros1(result: ExperimentResult, path: Path, truth: str) -> None:
    del truth  # a ROS 1 bag has no metadata record: the sidecar carries the truth
    rosbag1 = require("rosbags.rosbag1", "writing ROS 1 bags")
    b = _Builder(_typestore(ros1=True), ros1=True)
    with rosbag1.Writer(path) as writer:
        conns = {topic: writer.add_connection(topic, msgtype, typestore=b.store, callerid="/workbench_sim",
                                              latching=1 if topic == TOPIC_TF_STATIC else None)
                 for topic, msgtype in _TYPES.items()}
        for m in _messages(result, b):
            writer.write(conns[m.topic], m.log_time_ns, b.serialize(m.msg, _TYPES[m.topic]))


def _write_rosbag2(storage: str) -> Callable[[ExperimentResult, Path, str], None]:
    def write(result: ExperimentResult, path: Path, truth: str) -> None:
        rosbag2 = require("rosbags.rosbag2", "writing ROS 2 bags")
        plugin = rosbag2.StoragePlugin.MCAP if storage == "mcap" else rosbag2.StoragePlugin.SQLITE3
        b = _Builder(_typestore(ros1=False), ros1=False)
        with rosbag2.Writer(path, version=9, storage_plugin=plugin) as writer:
            writer.set_custom_data(TRUTH_KEY, truth)
            conns = {topic: writer.add_connection(topic, msgtype, typestore=b.store)
                     for topic, msgtype in _TYPES.items()}
            for m in _messages(result, b):
                writer.write(conns[m.topic], m.log_time_ns, b.serialize(m.msg, _TYPES[m.topic]))
    return write


def _write_mcap(result: ExperimentResult, path: Path, truth: str) -> None:
    mcap_writer = require("mcap.writer", "writing MCAP files")
    b = _Builder(_typestore(ros1=False), ros1=False)
    with path.open("xb") as fh:
        writer = mcap_writer.Writer(fh, compression=mcap_writer.CompressionType.ZSTD)
        writer.start(profile="ros2", library="workbench.sim")
        schemas: dict[str, int] = {}
        channels: dict[str, int] = {}
        for topic, msgtype in _TYPES.items():
            if msgtype not in schemas:
                msgdef, _ = b.store.generate_msgdef(msgtype, ros_version=2)
                schemas[msgtype] = writer.register_schema(name=msgtype, encoding="ros2msg",
                                                          data=msgdef.encode())
            channels[topic] = writer.register_channel(topic=topic, message_encoding="cdr",
                                                      schema_id=schemas[msgtype])
        seqs = dict.fromkeys(_TYPES, 0)
        for m in _messages(result, b):
            writer.add_message(channel_id=channels[m.topic], log_time=m.log_time_ns,
                               publish_time=m.log_time_ns, sequence=seqs[m.topic],
                               data=b.serialize(m.msg, _TYPES[m.topic]))
            seqs[m.topic] += 1
        record = json.loads(truth)
        meta = {k: json.dumps(record[k]) for k in _HEADLINE if k in record}
        meta["json"] = truth
        writer.add_metadata(TRUTH_KEY, meta)
        writer.finish()


_WRITERS: dict[str, Callable[[ExperimentResult, Path, str], None]] = {
    "ros1": _write_ros1,
    "ros2-sqlite3": _write_rosbag2("sqlite3"),
    "ros2-mcap": _write_rosbag2("mcap"),
    "mcap": _write_mcap,
}


def write_experiment(result: ExperimentResult, out_dir: Path, fmt: BagFormatName) -> Path:
    """Write ``result`` as a bag of format ``fmt`` in ``out_dir`` plus its ``<name>.truth.json``.

    Returns the bag's path (a file, or the rosbag2 directory). The sidecar is written first, then
    the bag in a temporary folder beside it (``.<name>.tmp-*``), renamed into place when complete:
    a bag in ``out_dir`` is always whole and has its sidecar. Writing the same run again (a retried
    task whose first attempt finished) returns the path: a bag whose sidecar holds this very truth
    is this run, since a run depends only on (config, seed, index). Refuses to overwrite anything
    else: raises :class:`SimError` when another bag of that name exists."""
    if fmt not in _WRITERS:
        raise SimError(f"unknown bag format {fmt!r}; choose one of {', '.join(BAG_FORMATS)}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = bag_path(out, result.name, fmt)
    truth = truth_json(result.truth)
    if path.exists():
        if _same_truth(truth_path(out, result.name), truth):
            return path
        raise SimError(f"{path}: exists already; write the campaign to an empty folder or remove it")
    write_text_atomic(truth_path(out, result.name), truth)
    tmp = Path(tempfile.mkdtemp(dir=out, prefix=f"{TEMP_PREFIX}{result.name}.tmp-"))
    try:
        try:
            _WRITERS[fmt](result, tmp / path.name, truth)
        except (OSError, ValueError, TypeError, KeyError) as err:
            raise SimError(f"{path}: cannot write the {fmt} bag ({err})") from err
        try:
            (tmp / path.name).rename(path)
        except OSError as err:  # a directory bag that appeared meanwhile (the same run, twice at once)
            if not (path.exists() and _same_truth(truth_path(out, result.name), truth)):
                raise SimError(f"{path}: cannot move the written bag into place ({err})") from err
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return path


TEMP_PREFIX = "."
"""Temporary folders of bags being written are ``.<name>.tmp-*`` in the campaign folder."""


def remove_partial_bags(out_dir: Path) -> None:
    """Remove the temporary folders of bags whose writer died (``.<name>.tmp-*`` in ``out_dir``)."""
    for tmp in Path(out_dir).glob(f"{TEMP_PREFIX}*.tmp-*"):
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)


def _same_truth(sidecar: Path, truth: str) -> bool:
    try:
        return sidecar.read_text(encoding="utf-8") == truth
    except OSError:
        return False
