"""Factories that write tiny real bags with known contents, with the real writer libraries."""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import yaml
from mcap.writer import CompressionType, IndexType, Writer
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2 import Writer as Rosbag2Writer
from rosbags.typesys import Stores, get_typestore

REALBAGS = Path(__file__).resolve().parents[2] / ".." / "shared" / "realbags"
"""<repo>/../shared/realbags: real robot logs beside the checkout (absent in a fresh clone)."""

ROS1_STORE = get_typestore(Stores.ROS1_NOETIC)
ROS2_STORE = get_typestore(Stores.ROS2_HUMBLE)


@dataclass(frozen=True)
class Sent:
    """One message as written: topic, type (pkg/msg/Type), log time and serialised bytes."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


def _string(store: object, text: str, ros1: bool) -> bytes:
    msg = store.types["std_msgs/msg/String"](data=text)  # type: ignore[attr-defined]
    if ros1:
        return bytes(store.serialize_ros1(msg, "std_msgs/msg/String"))  # type: ignore[attr-defined]
    return bytes(store.serialize_cdr(msg, "std_msgs/msg/String"))  # type: ignore[attr-defined]


def _int32(store: object, value: int, ros1: bool) -> bytes:
    msg = store.types["std_msgs/msg/Int32"](data=value)  # type: ignore[attr-defined]
    if ros1:
        return bytes(store.serialize_ros1(msg, "std_msgs/msg/Int32"))  # type: ignore[attr-defined]
    return bytes(store.serialize_cdr(msg, "std_msgs/msg/Int32"))  # type: ignore[attr-defined]


def sample_messages(ros1: bool, n: int = 30, start_ns: int = 1_700_000_000_000_000_000) -> list[Sent]:
    """Two topics (String, Int32), interleaved, written out of time order on purpose."""
    store = ROS1_STORE if ros1 else ROS2_STORE
    out = []
    for i in range(n):
        t = start_ns + i * 10_000_000
        out.append(Sent("/chatter", "std_msgs/msg/String", t, _string(store, f"hello {i}", ros1)))
        if i % 3 == 0:
            out.append(Sent("/count", "std_msgs/msg/Int32", t + 5_000_000, _int32(store, i, ros1)))
    # Swap neighbours so that the writer sees log times going backwards now and then.
    for i in range(0, len(out) - 1, 7):
        out[i], out[i + 1] = out[i + 1], out[i]
    return out


def listing(folder: Path) -> list[str]:
    """The sorted names in ``folder`` (to show that reading added no files)."""
    return sorted(p.name for p in folder.iterdir())


def in_time_order(sent: Sequence[Sent]) -> list[tuple[str, str, int, bytes]]:
    return [(s.topic, s.msgtype, s.log_time_ns, s.data) for s in sorted(sent, key=lambda s: s.log_time_ns)]


def write_ros1(path: Path, sent: Sequence[Sent], compression: str = "none",
               chunk_size: int | None = None) -> Path:
    writer = Ros1Writer(path)
    if compression != "none":
        writer.set_compression(getattr(Ros1Writer.CompressionFormat, compression.upper()))
    if chunk_size is not None:
        writer.chunk_threshold = chunk_size
    with writer:
        conns = {}
        for s in sent:
            if s.topic not in conns:
                conns[s.topic] = writer.add_connection(s.topic, s.msgtype, typestore=ROS1_STORE)
            writer.write(conns[s.topic], s.log_time_ns, s.data)
    return path


def write_rosbag2(path: Path, sent: Sequence[Sent], storage: str = "sqlite3",
                  compression: str = "none") -> Path:
    plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
    writer = Rosbag2Writer(path, version=9, storage_plugin=plugin)
    if compression != "none":
        writer.set_compression(getattr(CompressionMode, compression.upper()), CompressionFormat.ZSTD)
    with writer:
        conns = {}
        for s in sent:
            if s.topic not in conns:
                conns[s.topic] = writer.add_connection(s.topic, s.msgtype, typestore=ROS2_STORE)
            writer.write(conns[s.topic], s.log_time_ns, s.data)
    return path


def join_rosbag2(path: Path, parts: Sequence[Sequence[Sent]], storage: str = "sqlite3") -> Path:
    """One rosbag2 bag at ``path`` whose storage files ``split_<i>`` hold ``parts[i]`` (rosbags cannot
    split a bag, so one bag per part is written and their files joined under one metadata.yaml)."""
    suffix = "db3" if storage == "sqlite3" else "mcap"
    written = [write_rosbag2(path.with_name(f"{path.name}-part{i}"), sent, storage)
               for i, sent in enumerate(parts)]
    path.mkdir()
    for i, part in enumerate(written):
        shutil.move(part / f"{part.name}.{suffix}", path / f"split_{i}.{suffix}")
    meta = yaml.safe_load((written[0] / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    info["relative_file_paths"] = [f"split_{i}.{suffix}" for i in range(len(parts))]
    info["files"] = []
    info["message_count"] = sum(len(sent) for sent in parts)
    for entry in info["topics_with_message_count"]:
        name = entry["topic_metadata"]["name"]
        entry["message_count"] = sum(1 for sent in parts for s in sent if s.topic == name)
    (path / "metadata.yaml").write_text(yaml.safe_dump(meta))
    return path


MCAP_COMPRESSION = {"none": CompressionType.NONE, "lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD}


def write_mcap(
    path: Path,
    sent: Sequence[Sent],
    *,
    ros1: bool = False,
    profile: str = "",
    compression: str = "zstd",
    chunked: bool = True,
    summary_complete: bool = True,
    chunk_size: int = 1024,
    extra_json_channel: bool = False,
) -> Path:
    """An MCAP with ros1msg/ros1 or ros2msg/cdr schemas written by the plain mcap writer."""
    store = ROS1_STORE if ros1 else ROS2_STORE
    schema_encoding, message_encoding = ("ros1msg", "ros1") if ros1 else ("ros2msg", "cdr")
    with path.open("wb") as stream:
        writer = Writer(
            stream,
            chunk_size=chunk_size,
            compression=MCAP_COMPRESSION[compression],
            index_types=IndexType.ALL if summary_complete else IndexType.NONE,
            repeat_channels=summary_complete,
            repeat_schemas=summary_complete,
            use_chunking=chunked,
        )
        writer.start(profile=profile, library="workbench-tests")
        channels: dict[str, int] = {}
        for s in sent:
            if s.topic not in channels:
                msgdef = store.generate_msgdef(s.msgtype, ros_version=1 if ros1 else 2)[0]
                name = s.msgtype.replace("/msg/", "/") if ros1 else s.msgtype
                schema_id = writer.register_schema(name, schema_encoding, msgdef.encode())
                metadata = {"md5sum": store.generate_msgdef(s.msgtype, ros_version=1)[1]} if ros1 else {}
                channels[s.topic] = writer.register_channel(s.topic, message_encoding, schema_id, metadata)
            writer.add_message(channels[s.topic], s.log_time_ns, s.data, s.log_time_ns)
        if extra_json_channel:
            schema_id = writer.register_schema("Note", "jsonschema", b"{}")
            channel = writer.register_channel("/notes", "json", schema_id)
            writer.add_message(channel, sent[0].log_time_ns, b'{"note": 1}', sent[0].log_time_ns)
        writer.finish()
    return path
