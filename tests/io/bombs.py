"""Factories of decompression bombs: tiny bags whose chunks inflate to hundreds of megabytes.

Each bomb holds a real WrenchStamped message, then a message of zeros, compressed together by the
real codec libraries in 1 MiB pieces (the test process never holds the inflated data), followed by
an intact chunk or message, so that a reader that refuses the bomb still reads the rest.
"""

from __future__ import annotations

import bz2
import struct
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from unittest import mock

import lz4.frame
import zstandard
from bagfiles import ROS1_STORE, ROS2_STORE
from mcap.data_stream import RecordBuilder
from mcap.records import Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Message, Schema, Statistics
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2 import Writer as Rosbag2Writer
from rosbags.rosbag2 import writer as rosbag2_writer

MB = 1 << 20
T0 = 1_700_000_000_000_000_000
WRENCH = "geometry_msgs/msg/WrenchStamped"
_ZEROS = bytes(MB)
_MESSAGE = struct.Struct("<BQHIQQ")  # MCAP message record head: opcode, length, channel, seq, times
_BZ2_STREAM = 4 * MB  # bz2 zeros as concatenated 4 MiB streams: 100 times faster to write than one


def wrench(ros1: bool, force_n: float = 1.0) -> bytes:
    """A serialised WrenchStamped (ROS 1 or CDR)."""
    store = ROS1_STORE if ros1 else ROS2_STORE
    t = store.types
    stamp = t["builtin_interfaces/msg/Time"](sec=1, nanosec=0)
    header = (t["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id="ft") if ros1
              else t["std_msgs/msg/Header"](stamp=stamp, frame_id="ft"))
    vector = t["geometry_msgs/msg/Vector3"]
    msg = t[WRENCH](header=header, wrench=t["geometry_msgs/msg/Wrench"](force=vector(x=force_n, y=0, z=0),
                                                                      torque=vector(x=0, y=0, z=0)))
    if ros1:
        return bytes(store.serialize_ros1(msg, WRENCH))
    return bytes(store.serialize_cdr(msg, WRENCH))


def _zero_pieces(n: int, piece: int = MB) -> Iterator[bytes]:
    while n > 0:
        yield _ZEROS[: min(n, piece)] if piece <= MB else bytes(min(n, piece))
        n -= piece


def compressed(codec: str, head: bytes, zeros: int, *, content_size: bool = True) -> bytes:
    """``head`` followed by ``zeros`` zero bytes, compressed with ``codec`` without holding them.

    ``content_size`` writes the total size into the zstd / lz4 frame header (a one-shot writer
    does; a streaming one does not)."""
    total = len(head) + zeros
    if codec == "zstd":
        zc = zstandard.ZstdCompressor(write_content_size=content_size).compressobj(
            size=total if content_size else -1)
        return zc.compress(head) + b"".join(zc.compress(p) for p in _zero_pieces(zeros)) + zc.flush()
    if codec == "lz4":
        lc = lz4.frame.LZ4FrameCompressor()
        start = lc.begin(source_size=total if content_size else 0)
        return start + lc.compress(head) + b"".join(lc.compress(p) for p in _zero_pieces(zeros)) + lc.flush()
    if codec == "bz2":
        full = bz2.compress(bytes(_BZ2_STREAM), 9)
        streams = [bz2.compress(head, 9)]
        streams += [full if len(p) == _BZ2_STREAM else bz2.compress(p, 9)
                    for p in _zero_pieces(zeros, _BZ2_STREAM)]
        return b"".join(streams)
    msg = f"no bomb for codec {codec!r}"
    raise ValueError(msg)


def write_mcap_bomb(path: Path, *, declared: int, inflated: int, codec: str = "zstd",
                    content_size: bool = True, summary: bool = True) -> Path:
    """An MCAP file (mcap records) whose first chunk declares ``declared`` bytes uncompressed and
    inflates to ``inflated`` bytes: one real message, then one message of zeros. A second, intact
    chunk holds another real message. ``summary`` writes schemas, channels, statistics and chunk
    indexes after the data section (read from there), else only the data section (walked)."""
    builder = RecordBuilder()
    msgdef = ROS2_STORE.generate_msgdef(WRENCH, ros_version=2)[0].encode()
    schema = Schema(id=1, name=WRENCH, encoding="ros2msg", data=msgdef)
    channel = Channel(id=1, schema_id=1, topic="/ft_sensor/wrench", message_encoding="cdr", metadata={})
    Header(profile="ros2", library="workbench-tests bomb").write(builder)
    schema.write(builder)
    channel.write(builder)
    out = bytearray(b"\x89MCAP0\r\n") + builder.end()

    Message(channel_id=1, sequence=0, log_time=T0, publish_time=T0, data=wrench(False)).write(builder)
    first = builder.end()
    zeros = inflated - len(first) - _MESSAGE.size
    head = first + _MESSAGE.pack(0x05, zeros + _MESSAGE.size - 9, 1, 1, T0 + 1, T0 + 1)
    Message(channel_id=1, sequence=2, log_time=T0 + 2, publish_time=T0 + 2,
            data=wrench(False, 2.0)).write(builder)
    intact = builder.end()
    chunks = [(codec, compressed(codec, head, zeros, content_size=content_size), declared, T0, T0 + 1),
              ("zstd", zstandard.ZstdCompressor().compress(intact), len(intact), T0 + 2, T0 + 2)]
    indexes = []
    for name, data, size, start, end in chunks:
        offset = len(out)
        Chunk(compression=name, data=data, message_start_time=start, message_end_time=end,
              uncompressed_crc=0, uncompressed_size=size).write(builder)
        out += builder.end()
        indexes.append(ChunkIndex(message_start_time=start, message_end_time=end, chunk_start_offset=offset,
                                  chunk_length=len(out) - offset, message_index_offsets={},
                                  message_index_length=0, compression=name, compressed_size=len(data),
                                  uncompressed_size=size))
    DataEnd(data_section_crc=0).write(builder)
    out += builder.end()
    summary_start = len(out) if summary else 0
    if summary:
        schema.write(builder)
        channel.write(builder)
        Statistics(message_count=3, schema_count=1, channel_count=1, attachment_count=0, metadata_count=0,
                   chunk_count=2, message_start_time=T0, message_end_time=T0 + 2,
                   channel_message_counts={1: 3}).write(builder)
        for index in indexes:
            index.write(builder)
        out += builder.end()
    Footer(summary_start=summary_start, summary_offset_start=0, summary_crc=0).write(builder)
    out += builder.end() + b"\x89MCAP0\r\n"
    path.write_bytes(bytes(out))
    return path


def write_ros1_bomb(path: Path, *, codec: str, inflated: int, declared: int | None = None) -> Path:
    """A ROS 1 bag (rosbags writer, ``codec`` chunks) whose first chunk holds one real message and
    inflates to ``inflated`` bytes of records (the rest zeros); its header declares the real size,
    or ``declared`` when given. A second, intact chunk holds another message."""
    writer = Ros1Writer(path)
    writer.set_compression(getattr(Ros1Writer.CompressionFormat, codec.upper()))
    writer.chunk_threshold = 1
    plain = writer.compressor
    calls: list[int] = []

    def bomb_first(records: bytes) -> bytes:
        calls.append(len(records))
        if len(calls) > 1:
            return plain(records)
        return compressed(codec, records, inflated - len(records))

    writer.compressor = bomb_first
    with writer:
        conn = writer.add_connection("/netft_data", WRENCH, typestore=ROS1_STORE)
        writer.write(conn, T0, wrench(True))
        writer.write(conn, T0 + 1, wrench(True, 2.0))
    if declared is not None:
        raw = bytearray(path.read_bytes())
        at = raw.index(b"size=") + len(b"size=")  # the first chunk's header: the only 'size' field before it
        raw[at : at + 4] = struct.pack("<I", declared)
        path.write_bytes(bytes(raw))
    return path


def write_rosbag2_message_bomb(path: Path, *, inflated: int, content_size: bool = True,
                               storage: str = "sqlite3") -> Path:
    """A rosbag2 bag with per-message zstd compression (rosbags writer) whose first payload is a
    zstd frame inflating to ``inflated`` bytes (a real message, then zeros); the second is intact."""
    real = rosbag2_writer.zstd
    first = wrench(False)
    shim = SimpleNamespace(compress=lambda data: compressed("zstd", data, inflated - len(data),
                                                              content_size=content_size)
                           if data == first else real.compress(data))
    writer = Rosbag2Writer(path, version=9, storage_plugin=StoragePlugin[storage.upper()])
    writer.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    with mock.patch.object(rosbag2_writer, "zstd", shim), writer:
        conn = writer.add_connection("/ft_sensor/wrench", WRENCH, typestore=ROS2_STORE)
        writer.write(conn, T0, first)
        writer.write(conn, T0 + 1, wrench(False, 2.0))
    return path
