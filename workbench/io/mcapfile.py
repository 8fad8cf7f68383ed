"""MCAP files, written by rosbag2 or by anything else.

The ``mcap`` library reads the header and the summary section. When the summary is complete (chunk
indexes, and every channel and schema they refer to), chunks are read straight from the chunk
indexes. Otherwise (no summary, a summary without schemas or channels, a truncated file) the data
section is walked once at open to find schemas, channels and chunks, as the MCAP spec's
conformance inputs require. Messages inside a chunk are parsed here, into ``memoryview`` slices of
the decompressed chunk, which is about three times faster than the library's record objects.
"""

from __future__ import annotations

import io
import os
import struct
from collections import Counter
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from operator import itemgetter
from pathlib import Path

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Schema
from mcap.summary import Summary

from workbench.core.errors import BagError
from workbench.io.compression import decompress, decompress_partial
from workbench.io.names import normalize_msgtype
from workbench.io.sniff import MCAP_MAGIC, mcap_header
from workbench.io.storage import StorageFile, StorageTopic
from workbench.io.timeline import Loader, Segment
from workbench.io.types import Connection, Health, RawMessage

__all__ = ["McapStorage"]

_OP_FOOTER = 0x02
_OP_SCHEMA = 0x03
_OP_CHANNEL = 0x04
_OP_MESSAGE = 0x05
_OP_CHUNK = 0x06
_OP_DATA_END = 0x0F

_RECORD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<HIQQ")
_CHUNK_HEAD = struct.Struct("<QQQII")
_U64 = struct.Struct("<Q")
_MESSAGE_HEAD = _RECORD.size + _MESSAGE.size
_LOOSE_BLOCK_BYTES = 32 << 20

_ROS_SCHEMA_ENCODINGS = frozenset({"ros1msg", "ros2msg", "ros2idl"})
_READ_ERRORS = (McapError, struct.error, ValueError, EOFError, OSError, KeyError, IndexError,
                UnicodeDecodeError, zstandard.ZstdError)

_PREFETCHED = frozenset({"zstd", "bz2"})
"""Chunk compressions read and decompressed ahead in a helper thread (see workbench.io.timeline).
Measured on 2 cores: zstd chunks ingest 10 to 18 % faster so; uncompressed and lz4 chunks gain
nothing (0 to 3 % slower: their cheap read then warms the other core's cache, not the decoding one's)."""

_Found = list[tuple[int, int, int, int]]
"""(log_time_ns, channel_id, payload start, payload end) per message found in a record buffer."""


@dataclass(frozen=True, slots=True)
class _Block:
    """A chunk record, or a run of records outside chunks, at ``offset`` .. ``offset + length``."""

    offset: int
    length: int
    chunk: bool
    start_ns: int
    end_ns: int
    channels: frozenset[int] | None
    compression: str = ""


def _parse_records(buf: bytes | memoryview, wanted: Mapping[int, object] | None,
                   found: _Found, others: list[tuple[int, int, int]] | None = None) -> bool:
    """Append the messages in the record stream ``buf`` to ``found`` (only channels in ``wanted``
    unless None); schema and channel records go to ``others`` as (opcode, start, end).
    Returns False when the buffer ends inside a record."""
    pos = 0
    size = len(buf)
    unpack_record = _RECORD.unpack_from
    unpack_message = _MESSAGE.unpack_from
    while pos < size:
        if pos + 9 > size:
            return False
        opcode, length = unpack_record(buf, pos)
        body = pos + 9
        end = body + length
        if end > size:
            return False
        if opcode == _OP_MESSAGE:
            channel, _seq, log_time, _publish = unpack_message(buf, body)
            if wanted is None or channel in wanted:
                found.append((log_time, channel, body + 22, end))
        elif others is not None and opcode in {_OP_SCHEMA, _OP_CHANNEL}:
            others.append((opcode, body, end))
        pos = end
    return True


def _chunk_payload(raw: bytes) -> tuple[bytes | memoryview, bool, str, str]:
    """(decompressed records, complete, compression, problem) of the chunk record ``raw`` (possibly
    cut short). ``problem`` says why a chunk that is not complete was refused or cut off ('' when
    it is just damaged or short): a declared size above the decompression limit, or data that
    inflates past its declared size (then only the declared size is kept, see workbench.io.compression).

    The records of an uncompressed chunk are a ``memoryview`` of ``raw``: not copied."""
    _start, _end, size, _crc, name_length = _CHUNK_HEAD.unpack_from(raw, 9)
    pos = 9 + _CHUNK_HEAD.size
    compression = raw[pos : pos + name_length].decode("utf-8")
    pos += name_length
    (records_length,) = _U64.unpack_from(raw, pos)
    pos += 8
    data = memoryview(raw)[pos : pos + records_length]
    problem = ""
    if len(data) == records_length:
        try:
            return decompress(compression, data, size), True, compression, ""
        except BagError as err:
            problem = str(err)
        except (OSError, ValueError, EOFError, RuntimeError, zstandard.ZstdError):
            pass
    return decompress_partial(compression, data, size), False, compression, problem


def _damaged(problem: str) -> str:
    return f"is damaged ({problem})" if problem else "is damaged or cut short"


def _summary_is_complete(summary: Summary | None) -> bool:
    """Whether chunks can be read from the summary alone (see the module docstring)."""
    if summary is None or not summary.chunk_indexes:
        return False
    stats = summary.statistics
    if stats is not None and (stats.channel_count != len(summary.channels)
                              or stats.schema_count != len(summary.schemas)):
        return False
    if not summary.channels:
        return False
    if any(ch.schema_id != 0 and ch.schema_id not in summary.schemas for ch in summary.channels.values()):
        return False
    return all(cid in summary.channels
               for index in summary.chunk_indexes for cid in index.message_index_offsets)


class McapStorage(StorageFile):
    """One MCAP file (rosbag2 storage or standalone)."""

    storage = "mcap"

    def __init__(self, path: Path, health: Health, shown_path: Path | None = None, *,
                 count: bool = False) -> None:
        super().__init__(path, health, shown_path)
        del count  # statistics give counts for free, when the file has them
        try:
            self._file = path.open("rb")
        except OSError as err:
            msg = f"{self.shown_path}: cannot be read: {err.strerror or err}"
            raise BagError(msg) from err
        try:
            self._open()
        except BaseException:
            self.close()
            raise

    def _open(self) -> None:
        fd = self._file.fileno()
        self._fd = fd
        self._size = os.fstat(fd).st_size
        head = os.pread(fd, 4096, 0)
        if not head.startswith(MCAP_MAGIC):
            msg = f"{self.shown_path}: not an MCAP file (no MCAP magic)"
            raise BagError(msg)
        self.profile, self.library = mcap_header(head)
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._counts: dict[int, int] | None = None
        self._blocks: list[_Block] = []
        self._walk_range: tuple[int, int, int] | None = None
        summary = self._read_summary()
        if _summary_is_complete(summary):
            assert summary is not None
            self._schemas = dict(summary.schemas)
            self._channels = dict(summary.channels)
            self._blocks = [
                _Block(index.chunk_start_offset, index.chunk_length, True, index.message_start_time,
                       index.message_end_time, frozenset(index.message_index_offsets) or None,
                       index.compression)
                for index in summary.chunk_indexes
            ]
            compressions = {index.compression for index in summary.chunk_indexes}
        else:
            self.splittable = False
            compressions = self._walk()
        stats = summary.statistics if summary is not None else None
        if stats is not None:
            self._counts = dict(stats.channel_message_counts)
            self._stats_range = (
                (stats.message_start_time, stats.message_end_time, stats.message_count)
                if stats.message_count else None
            )
        else:
            self._stats_range = self._walk_range
        names = {c or "none" for c in compressions}
        self.compression = names.pop() if len(names) == 1 else ("mixed" if names else "none")
        self.topics = tuple(self._topic(channel) for channel in sorted(self._channels.values(),
                                                                        key=lambda c: c.id))

    def _topic(self, channel: Channel) -> StorageTopic:
        schema = self._schemas.get(channel.schema_id)
        name = schema.name if schema is not None else ""
        encoding = schema.encoding if schema is not None else ""
        meta = channel.metadata
        counts = self._counts
        return StorageTopic(
            id=channel.id,
            topic=channel.topic,
            msgtype=normalize_msgtype(name) if encoding in _ROS_SCHEMA_ENCODINGS else name,
            encoding=channel.message_encoding,
            msgdef=schema.data.decode("utf-8", "replace") if schema is not None else "",
            msgdef_format=encoding,
            digest=meta.get("md5sum") or meta.get("topic_type_hash") or meta.get("type_description_hash", ""),
            qos=meta.get("offered_qos_profiles", ""),
            n_messages=counts.get(channel.id, 0) if counts is not None else None,
        )

    def _read_summary(self) -> Summary | None:
        if self._size < 2 * len(MCAP_MAGIC) or os.pread(self._fd, 8, self._size - 8) != MCAP_MAGIC:
            self.health.damage(f"{self.shown_path.name}: no MCAP footer (file truncated?); "
                               "reading the data section as far as it goes")
            return None
        try:
            self._file.seek(0)
            return SeekingReader(self._file).get_summary()
        except _READ_ERRORS as err:
            self.health.damage(f"{self.shown_path.name}: summary section unreadable ({type(err).__name__}); "
                               "reading the data section instead")
            return None

    def _register(self, buf: bytes | memoryview, records: list[tuple[int, int, int]]) -> None:
        for opcode, start, end in records:
            stream = ReadDataStream(io.BytesIO(buf[start:end]))
            if opcode == _OP_SCHEMA:
                schema = Schema.read(stream)
                self._schemas.setdefault(schema.id, schema)
            else:
                channel = Channel.read(stream)
                self._channels.setdefault(channel.id, channel)

    def _walk(self) -> set[str]:
        """Find schemas, channels and message blocks by reading the data section from the start."""
        fd, size = self._fd, self._size
        name = self.shown_path.name
        compressions: set[str] = set()
        counts: Counter[int] = Counter()
        first, last = 2**64, -1
        pos = len(MCAP_MAGIC)
        loose: list[int] = []  # offset, end, start_ns, end_ns of the open loose block
        loose_channels: set[int] = set()
        ended = False

        def flush() -> None:
            if loose:
                self._blocks.append(_Block(loose[0], loose[1] - loose[0], False, loose[2], loose[3],
                                           frozenset(loose_channels)))
                loose.clear()
                loose_channels.clear()

        try:
            while pos + 9 <= size:
                opcode, length = _RECORD.unpack(os.pread(fd, 9, pos))
                end = pos + 9 + length
                if opcode in {_OP_DATA_END, _OP_FOOTER}:
                    ended = True
                    break
                if end > size and opcode != _OP_CHUNK:
                    self.health.damage(f"{name}: file ends inside a record at offset {pos} (truncated)")
                    break
                if opcode == _OP_MESSAGE:
                    channel, _seq, log_time, _publish = _MESSAGE.unpack(os.pread(fd, 22, pos + 9))
                    counts[channel] += 1
                    first, last = min(first, log_time), max(last, log_time)
                    if not loose:
                        loose.extend((pos, end, log_time, log_time))
                    loose[1] = end
                    loose[2], loose[3] = min(loose[2], log_time), max(loose[3], log_time)
                    loose_channels.add(channel)
                    if loose[1] - loose[0] > _LOOSE_BLOCK_BYTES:
                        flush()
                elif opcode in {_OP_SCHEMA, _OP_CHANNEL}:
                    buf = os.pread(fd, 9 + length, pos)
                    self._register(buf, [(opcode, 9, len(buf))])
                elif opcode == _OP_CHUNK:
                    flush()
                    raw = os.pread(fd, min(end, size) - pos, pos)
                    records, complete, compression, problem = _chunk_payload(raw)
                    compressions.add(compression)
                    found: _Found = []
                    others: list[tuple[int, int, int]] = []
                    intact = _parse_records(records, None, found, others)
                    self._register(records, others)
                    if found:
                        times = [entry[0] for entry in found]
                        block_first, block_last = min(times), max(times)
                        first, last = min(first, block_first), max(last, block_last)
                        counts.update(entry[1] for entry in found)
                        self._blocks.append(_Block(pos, len(raw), True, block_first, block_last,
                                                   frozenset(entry[1] for entry in found), compression))
                    if end > size or not complete or not intact:
                        self.health.damage(f"{name}: chunk at offset {pos} {_damaged(problem)}; "
                                           f"{len(found)} messages recovered from it")
                    if end > size:
                        break
                pos = end
        except _READ_ERRORS as err:
            self.health.damage(f"{name}: data section unreadable at offset {pos} "
                               f"({type(err).__name__}: {err})")
        flush()
        if not ended:
            self.health.damage(f"{name}: data section ends without a DataEnd record (truncated); "
                               f"{sum(counts.values())} messages found")
        if counts:
            self._walk_range = (first, last, sum(counts.values()))
        return compressions

    def time_range(self) -> tuple[int, int, int] | None:
        return self._stats_range

    def segments(self, wanted: Mapping[int, Connection], rank: int) -> list[Segment]:
        conns = dict(wanted)
        segments = []
        for block in self._blocks:
            if block.channels is not None and block.channels.isdisjoint(conns):
                continue
            fetch = self._fetcher(block, conns) if block.compression in _PREFETCHED else None
            segments.append(Segment(block.start_ns, block.end_ns, (rank, block.offset),
                                    self._loader(block, conns), fetch, block.length))
        return segments

    def _loader(self, block: _Block, conns: dict[int, Connection]) -> Loader:
        def load() -> Iterator[RawMessage]:
            return self._fetch(block, conns)()
        return load

    def _fetcher(self, block: _Block, conns: dict[int, Connection]) -> Callable[[], Loader]:
        def fetch() -> Loader:
            return self._fetch(block, conns)
        return fetch

    def _fetch(self, block: _Block, conns: dict[int, Connection]) -> Loader:
        """Read and decompress ``block`` (no health records: this may run in the prefetch thread)."""
        try:
            raw = os.pread(self._fd, block.length, block.offset)
            problem = ""
            if block.chunk:
                data, complete, _compression, problem = _chunk_payload(raw)
            else:
                data, complete = raw, len(raw) == block.length
        except _READ_ERRORS as err:
            error = err

            def unreadable() -> Iterator[RawMessage]:
                self.health.damage(f"{self.shown_path.name}: chunk at offset {block.offset} unreadable "
                                   f"({type(error).__name__}: {error})")
                return iter(())
            return unreadable

        def load() -> Iterator[RawMessage]:
            return self._messages(block, conns, data, complete, problem)
        return load

    def _messages(self, block: _Block, conns: dict[int, Connection], data: bytes | memoryview,
                  complete: bool, problem: str = "") -> Iterator[RawMessage]:
        found: _Found = []
        try:
            intact = _parse_records(data, conns, found)
        except _READ_ERRORS as err:
            self.health.damage(f"{self.shown_path.name}: chunk at offset {block.offset} unreadable "
                               f"({type(err).__name__}: {err})")
            return
        if not (complete and intact):
            self.health.damage(f"{self.shown_path.name}: chunk at offset {block.offset} {_damaged(problem)}; "
                               f"{len(found)} messages recovered from it")
        if any(found[i][0] > found[i + 1][0] for i in range(len(found) - 1)):
            found.sort(key=itemgetter(0))
        view = memoryview(data)
        for log_time, channel, start, end in found:
            yield RawMessage(conns[channel], log_time, view[start:end])

    def first_payload(self) -> bytes | None:
        everything = {topic.id: Connection(topic.id, topic.topic, topic.msgtype, topic.encoding)
                      for topic in self.topics}
        for segment in sorted(self.segments(everything, 0), key=lambda s: s.start_ns):
            for message in segment.load():
                return bytes(message.data[:8])
        return None

    def close(self) -> None:
        file = getattr(self, "_file", None)
        if file is not None:
            file.close()
