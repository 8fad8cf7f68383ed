"""Factories that write tiny real bags with known contents, using the real writer libraries.

``write_bag(path, fmt, clouds, wrenches)`` writes PointCloud2 and WrenchStamped messages (plus a
static tf) in one of the formats the workbench reads: ``ros1`` (rosbags rosbag1 writer),
``ros2-sqlite3`` / ``ros2-mcap`` (rosbags rosbag2 writer), ``mcap-ros2`` / ``mcap-ros1`` (the mcap
writer with ros2msg/cdr or ros1msg/ros1 schemas).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

CLOUD_TOPIC = "/camera/points"
WRENCH_TOPIC = "/ft_sensor/wrench"
T0_NS = 1_700_000_000_000_000_000

FORMATS = ("ros1", "ros2-sqlite3", "ros2-mcap", "mcap-ros2", "mcap-ros1")


@dataclass
class Cloud:
    stamp_ns: int
    xyz: np.ndarray  # (N, 3) float32, may hold NaN rows
    frame_id: str = "camera_optical"
    log_ns: int | None = None  # log time; the header stamp when None


@dataclass
class WrenchSample:
    stamp_ns: int
    force: tuple[float, float, float]
    torque: tuple[float, float, float]
    frame_id: str = "ft"
    log_ns: int | None = None


def make_clouds(n: int, n_points: int, seed: int = 0, nan_every: int = 0) -> list[Cloud]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        xyz = rng.normal(0, 2, (n_points, 3)).astype(np.float32)
        if nan_every:
            xyz[::nan_every] = np.nan
        out.append(Cloud(T0_NS + i * 100_000_000, xyz))
    return out


def make_wrenches(n: int, seed: int = 0, hz: float = 500.0) -> list[WrenchSample]:
    rng = np.random.default_rng(seed + 1)
    vals = rng.normal(0, 5, (n, 6))
    return [WrenchSample(T0_NS + int(i * 1e9 / hz), tuple(vals[i, :3]), tuple(vals[i, 3:]))
            for i in range(n)]


def _typestore(ros1: bool):
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)


def _messages(ts, clouds: list[Cloud], wrenches: list[WrenchSample], ros1: bool):
    """Yield (log_ns, topic, msgtype, message object) in time order."""
    pc2 = ts.types["sensor_msgs/msg/PointCloud2"]
    pf = ts.types["sensor_msgs/msg/PointField"]
    hdr = ts.types["std_msgs/msg/Header"]
    time_t = ts.types["builtin_interfaces/msg/Time"]
    ws = ts.types["geometry_msgs/msg/WrenchStamped"]
    wr = ts.types["geometry_msgs/msg/Wrench"]
    v3 = ts.types["geometry_msgs/msg/Vector3"]

    def header(stamp: int, frame: str):
        t = time_t(sec=stamp // 10**9, nanosec=stamp % 10**9)
        return hdr(seq=0, stamp=t, frame_id=frame) if ros1 else hdr(stamp=t, frame_id=frame)

    items = []
    fields = [pf(name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate("xyz")]
    for c in clouds:
        n = c.xyz.shape[0]
        data = np.ascontiguousarray(c.xyz, dtype=np.float32).view(np.uint8).reshape(-1)
        msg = pc2(header=header(c.stamp_ns, c.frame_id), height=1, width=n, fields=fields,
                  is_bigendian=False, point_step=12, row_step=12 * n, data=data,
                  is_dense=not np.isnan(c.xyz).any())
        log_ns = c.stamp_ns if c.log_ns is None else c.log_ns
        items.append((log_ns, CLOUD_TOPIC, "sensor_msgs/msg/PointCloud2", msg))
    for w in wrenches:
        msg = ws(header=header(w.stamp_ns, w.frame_id),
                 wrench=wr(force=v3(x=w.force[0], y=w.force[1], z=w.force[2]),
                           torque=v3(x=w.torque[0], y=w.torque[1], z=w.torque[2])))
        log_ns = w.stamp_ns if w.log_ns is None else w.log_ns
        items.append((log_ns, WRENCH_TOPIC, "geometry_msgs/msg/WrenchStamped", msg))
    items.sort(key=lambda x: (x[0], x[1]))
    return items


def write_bag(path: Path, fmt: str, clouds: list[Cloud], wrenches: list[WrenchSample]) -> Path:
    """Write a bag and return the path to give to the workbench (file or rosbag2 directory)."""
    ros1 = fmt in ("ros1", "mcap-ros1")
    ts = _typestore(ros1)
    items = _messages(ts, clouds, wrenches, ros1)
    if fmt == "ros1":
        from rosbags.rosbag1 import Writer as Writer1

        with Writer1(path) as w:
            conns = {}
            for log_ns, topic, msgtype, msg in items:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
                w.write(conns[topic], log_ns, ts.serialize_ros1(msg, msgtype))
        return path
    if fmt in ("ros2-sqlite3", "ros2-mcap"):
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

        storage = StoragePlugin.SQLITE3 if fmt == "ros2-sqlite3" else StoragePlugin.MCAP
        with Writer2(path, version=9, storage_plugin=storage) as w:
            conns = {}
            for log_ns, topic, msgtype, msg in items:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
                w.write(conns[topic], log_ns, ts.serialize_cdr(msg, msgtype))
        return path
    if fmt in ("mcap-ros2", "mcap-ros1"):
        from mcap.writer import Writer as McapWriter

        with path.open("wb") as fh:
            w = McapWriter(fh)
            w.start(profile="ros1" if ros1 else "ros2", library="workbench-tests")
            chans: dict[str, int] = {}
            for log_ns, topic, msgtype, msg in items:
                if topic not in chans:
                    name = msgtype.replace("/msg/", "/") if ros1 else msgtype
                    text = ts.generate_msgdef(msgtype, ros_version=1 if ros1 else 2)[0]
                    sid = w.register_schema(name, "ros1msg" if ros1 else "ros2msg", text.encode())
                    chans[topic] = w.register_channel(topic, "ros1" if ros1 else "cdr", sid)
                data = ts.serialize_ros1(msg, msgtype) if ros1 else ts.serialize_cdr(msg, msgtype)
                w.add_message(chans[topic], log_time=log_ns, publish_time=log_ns, data=bytes(data))
            w.finish()
        return path
    raise ValueError(f"unknown format {fmt!r}")


def bag_name(fmt: str) -> str:
    return {"ros1": "run.bag", "ros2-sqlite3": "run_db3", "ros2-mcap": "run_mcap",
            "mcap-ros2": "run2.mcap", "mcap-ros1": "run1.mcap"}[fmt]
