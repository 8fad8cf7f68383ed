"""ROS 1 bags (rosbag format 2.0): uncompressed, bz2 and lz4 chunks, indexed or not.

An intact bag is opened from its index (connection and chunk-info records at ``index_pos``).
When the index is missing or unreadable (``index_pos`` 0 as left by a killed ``rosbag record``,
an index beyond the end of a truncated file, damaged index records), the file is scanned record by
record from the start instead: connection records and chunks (decompressed, a cut-short last chunk
as far as it goes) give whatever messages are there, and the health says how many were recovered.

Payloads are ``memoryview`` slices of the decompressed chunk; messages are parsed here rather than
with rosbags, which copies every payload and parses each record header into a dict.
"""

from __future__ import annotations

import os
import struct
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from operator import itemgetter
from pathlib import Path

import zstandard

from workbench.core.errors import BagError
from workbench.io.compression import decompress, decompress_partial
from workbench.io.names import normalize_msgtype
from workbench.io.reader import BagReader
from workbench.io.sniff import ROS1_MAGIC
from workbench.io.timeline import Segment
from workbench.io.types import BagSummary, Connection, RawMessage

__all__ = ["Ros1Reader"]

_OP_MSGDATA = 0x02
_OP_BAGHEADER = 0x03
_OP_IDXDATA = 0x04
_OP_CHUNK = 0x05
_OP_CHUNKINFO = 0x06
_OP_CONNECTION = 0x07

_U32 = struct.Struct("<I").unpack_from
_U64 = struct.Struct("<Q").unpack_from
_TIME = struct.Struct("<II").unpack_from
_CODEC_ERRORS = (OSError, ValueError, EOFError, RuntimeError, zstandard.ZstdError)
_PARSE_ERRORS = (struct.error, ValueError, KeyError, IndexError, UnicodeDecodeError)

_Found = list[tuple[int, int, int, int]]
"""(log_time_ns, connection id, payload start, payload end) per message found in a chunk."""


class _ShortError(Exception):
    """The file ends inside a record."""


@dataclass(frozen=True, slots=True)
class _Chunk:
    pos: int
    data_pos: int
    data_len: int
    compression: str
    size: int
    start_ns: int
    end_ns: int
    counts: Mapping[int, int]


def _fields(buf: bytes, start: int, end: int) -> dict[bytes, bytes]:
    """The ``name=value`` fields of a record header stored in ``buf[start:end]``."""
    fields: dict[bytes, bytes] = {}
    pos = start
    while pos < end:
        (length,) = _U32(buf, pos)
        pos += 4
        stop = pos + length
        if stop > end:
            msg = "header field runs past the header"
            raise ValueError(msg)
        name, sep, value = buf[pos:stop].partition(b"=")
        if not sep:
            msg = "header field without '='"
            raise ValueError(msg)
        fields[name] = value
        pos = stop
    return fields


def _time(value: bytes) -> int:
    sec, nsec = _TIME(value, 0)
    return int(sec) * 1_000_000_000 + int(nsec)


def _text(value: bytes | None) -> str:
    return value.decode("utf-8", "replace") if value else ""


def _as_bytes(data: bytes | memoryview) -> bytes:
    """``data`` as bytes (the codecs return bytes for bytes input: no copy then)."""
    return data if isinstance(data, bytes) else bytes(data)


def _scan(buf: bytes, wanted: Mapping[int, object] | None,
          connections: dict[int, Connection] | None) -> tuple[_Found, bool]:
    """Messages in the chunk records ``buf`` (only connections in ``wanted`` unless None).

    Connection records found are added to ``connections`` when given. Returns the messages and
    whether the buffer held only whole, well-formed records.
    """
    found: _Found = []
    pos = 0
    size = len(buf)
    find = buf.find
    try:
        while pos < size:
            if pos + 4 > size:
                return found, False
            (header_len,) = _U32(buf, pos)
            header_start = pos + 4
            header_end = header_start + header_len
            if header_end + 4 > size:
                return found, False
            (data_len,) = _U32(buf, header_end)
            data_start = header_end + 4
            data_end = data_start + data_len
            if data_end > size:
                return found, False
            op = conn = log_time = -1
            field = header_start
            while field < header_end:
                (length,) = _U32(buf, field)
                field += 4
                eq = find(b"=", field, field + length)
                if eq < 0:
                    return found, False
                name = buf[field:eq]
                if name == b"op":
                    op = buf[eq + 1]
                elif name == b"conn":
                    (conn,) = _U32(buf, eq + 1)
                elif name == b"time":
                    sec, nsec = _TIME(buf, eq + 1)
                    log_time = sec * 1_000_000_000 + nsec
                field += length
            if op == _OP_MSGDATA:
                if log_time < 0 or conn < 0:
                    return found, False
                if wanted is None or conn in wanted:
                    found.append((log_time, conn, data_start, data_end))
            elif op == _OP_CONNECTION and connections is not None:
                conn_obj = _connection(_fields(buf, header_start, header_end), buf[data_start:data_end])
                connections.setdefault(conn_obj.id, conn_obj)
            pos = data_end
    except _PARSE_ERRORS:
        return found, False
    return found, True


def _connection(fields: Mapping[bytes, bytes], data: bytes) -> Connection:
    info = _fields(data, 0, len(data))
    return Connection(
        id=int(_U32(fields[b"conn"], 0)[0]),
        topic=_text(fields.get(b"topic") or info.get(b"topic")),
        msgtype=normalize_msgtype(_text(info.get(b"type"))),
        encoding="ros1",
        msgdef=_text(info.get(b"message_definition")),
        msgdef_format="ros1msg",
        digest=_text(info.get(b"md5sum")),
    )


class Ros1Reader(BagReader):
    """A ROS 1 bag (format 2.0). See the module docstring for the recovery of damaged bags."""

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        try:
            self._file = path.open("rb")
        except OSError as err:
            msg = f"{path}: cannot be read: {err.strerror or err}"
            raise BagError(msg) from err
        try:
            self._open()
        except BaseException:
            self._file.close()
            raise

    # -- opening -----------------------------------------------------------------------------

    def _record_at(self, pos: int) -> tuple[dict[bytes, bytes], int, int]:
        """(header fields, data offset, data length) of the record at ``pos``; _ShortError past the end."""
        raw = os.pread(self._fd, 4, pos)
        if len(raw) < 4:
            raise _ShortError
        (header_len,) = _U32(raw, 0)
        if pos + 8 + header_len > self._size:
            raise _ShortError
        raw = os.pread(self._fd, header_len + 4, pos + 4)
        (data_len,) = _U32(raw, header_len)
        return _fields(raw, 0, header_len), pos + 8 + header_len, data_len

    def _open(self) -> None:
        self._fd = self._file.fileno()
        self._size = os.fstat(self._fd).st_size
        magic = os.pread(self._fd, len(ROS1_MAGIC), 0)
        if magic != ROS1_MAGIC:
            msg = f"{self.path}: not a ROS 1 bag (format 2.0)" if magic else f"{self.path}: empty file"
            raise BagError(msg)
        self._connections: dict[int, Connection] = {}
        self._chunks: list[_Chunk] = []
        self._reported: set[int] = set()  # chunks whose damage the recovery scan already reported
        indexed = False
        scan_from: int | None = None
        try:
            fields, data_pos, data_len = self._record_at(len(ROS1_MAGIC))
            if fields.get(b"op") != bytes([_OP_BAGHEADER]):
                msg = "first record is not a bag header"
                raise ValueError(msg)
            index_pos = int(_U64(fields[b"index_pos"], 0)[0])
            conn_count = int(_U32(fields[b"conn_count"], 0)[0])
            chunk_count = int(_U32(fields[b"chunk_count"], 0)[0])
            scan_from = data_pos + data_len if data_pos + data_len <= self._size else None
            if scan_from is None:
                reason = f"bag header cut short ({self._size} bytes in the file)"
            elif index_pos == 0:
                reason = "bag is not indexed (index_pos is 0: recording did not finish)"
            elif index_pos >= self._size and (conn_count or chunk_count):
                reason = f"index at offset {index_pos} lies past the end of the file ({self._size} bytes)"
            else:
                reason = self._read_index(index_pos, conn_count, chunk_count)
                indexed = not reason
        except (_ShortError, *_PARSE_ERRORS) as err:
            reason = f"bag header unreadable ({type(err).__name__})"
        if not indexed:
            self._connections.clear()
            self._chunks.clear()
            self._recover(reason, scan_from)
        self._finish(indexed)

    def _read_index(self, index_pos: int, conn_count: int, chunk_count: int) -> str:
        """Read connections and chunk infos from the index; returns why it failed ('' when it did not)."""
        pos = index_pos
        try:
            for _ in range(conn_count):
                fields, data_pos, data_len = self._record_at(pos)
                if fields.get(b"op") != bytes([_OP_CONNECTION]):
                    return f"index damaged: expected a connection record at offset {pos}"
                conn = _connection(fields, os.pread(self._fd, data_len, data_pos))
                self._connections.setdefault(conn.id, conn)
                pos = data_pos + data_len
            infos = []
            for _ in range(chunk_count):
                fields, data_pos, data_len = self._record_at(pos)
                if fields.get(b"op") != bytes([_OP_CHUNKINFO]) or _U32(fields[b"ver"], 0)[0] != 1:
                    return f"index damaged: expected a chunk-info record (version 1) at offset {pos}"
                n = int(_U32(fields[b"count"], 0)[0])
                data = os.pread(self._fd, data_len, data_pos)
                counts = dict(struct.iter_unpack("<II", data[: 8 * n]))
                infos.append((int(_U64(fields[b"chunk_pos"], 0)[0]), _time(fields[b"start_time"]),
                              _time(fields[b"end_time"]), counts))
                pos = data_pos + data_len
            for chunk_pos, start_ns, end_ns, counts in infos:
                fields, data_pos, data_len = self._record_at(chunk_pos)
                if fields.get(b"op") != bytes([_OP_CHUNK]):
                    return f"index damaged: no chunk record at offset {chunk_pos}"
                self._chunks.append(_Chunk(chunk_pos, data_pos, data_len, _text(fields[b"compression"]),
                                           int(_U32(fields[b"size"], 0)[0]), start_ns, end_ns, counts))
        except _ShortError:
            return f"index damaged: a record at offset {pos} runs past the end of the file"
        except _PARSE_ERRORS as err:
            return f"index damaged near offset {pos} ({type(err).__name__}: {err})"
        return ""

    def _chunk_records(self, chunk: _Chunk) -> tuple[bytes, bool, str]:
        """The decompressed records of ``chunk``, whether they are complete, and why not when the
        chunk declares more than the decompression limit or inflates past its declared size ('' for
        plain damage). At most the declared size is kept (see workbench.io.compression)."""
        available = max(0, min(chunk.data_len, self._size - chunk.data_pos))
        data = os.pread(self._fd, available, chunk.data_pos)
        problem = ""
        if len(data) == chunk.data_len:
            try:
                return _as_bytes(decompress(chunk.compression, data, chunk.size)), True, ""
            except BagError as err:
                problem = f"{self.path.name}: chunk at offset {chunk.pos}: {err}"
            except _CODEC_ERRORS:
                pass
        return _as_bytes(decompress_partial(chunk.compression, data, chunk.size)), False, problem

    def _recover(self, reason: str, pos: int | None) -> None:
        """Scan records sequentially from ``pos`` to find connections and chunks."""
        total = 0
        note = ""
        while pos is not None and pos < self._size:
            try:
                fields, data_pos, data_len = self._record_at(pos)
            except _ShortError:
                note = f"; file ends inside the record at offset {pos}"
                break
            except _PARSE_ERRORS:
                note = f"; unreadable record at offset {pos}"
                break
            op = fields.get(b"op", b"\xff")[0]
            if op == _OP_CHUNK:
                try:
                    chunk = _Chunk(pos, data_pos, data_len, _text(fields[b"compression"]),
                                   int(_U32(fields[b"size"], 0)[0]), 0, 0, {})
                    records, complete, problem = self._chunk_records(chunk)
                except (*_PARSE_ERRORS, *_CODEC_ERRORS):
                    note = f"; chunk at offset {pos} unreadable"
                    break
                found, intact = _scan(records, None, self._connections)
                if found:
                    times = [entry[0] for entry in found]
                    self._chunks.append(replace(chunk, start_ns=min(times), end_ns=max(times),
                                                counts=Counter(entry[1] for entry in found)))
                    total += len(found)
                if not (complete and intact):
                    self._reported.add(pos)
                    note = (f"; {problem} ({len(found)} messages kept)" if problem else
                            f"; chunk at offset {pos} is cut short or damaged ({len(found)} messages kept)")
            elif op == _OP_CONNECTION:
                try:
                    conn = _connection(fields, os.pread(self._fd, data_len, data_pos))
                except _PARSE_ERRORS:
                    note = f"; connection record at offset {pos} unreadable"
                    break
                self._connections.setdefault(conn.id, conn)
            elif op not in {_OP_BAGHEADER, _OP_IDXDATA, _OP_CHUNKINFO, _OP_MSGDATA}:
                note = f"; unknown record (op {op}) at offset {pos}"
                break
            pos = data_pos + data_len
        self.health.damage(f"{reason}; recovered {total} messages from {len(self._chunks)} chunks "
                           f"by scanning the file{note}")

    def _finish(self, indexed: bool) -> None:
        self._indexed = indexed
        counts: Counter[int] = Counter()
        for chunk in self._chunks:
            counts.update(chunk.counts)
        self.connections = tuple(
            replace(conn, n_announced=counts.get(conn.id, 0) if indexed else None)
            for conn in sorted(self._connections.values(), key=lambda c: c.id)
        )
        names = {chunk.compression or "none" for chunk in self._chunks}
        with_messages = [chunk for chunk in self._chunks if chunk.counts]
        self.summary = BagSummary(
            path=self.path,
            format="ros1",
            storage="rosbag1",
            compression=names.pop() if len(names) == 1 else ("mixed" if names else "none"),
            files=(self.path,),
            size_bytes=self._size,
            start_ns=min((c.start_ns for c in with_messages), default=None),
            end_ns=max((c.end_ns for c in with_messages), default=None),
            n_announced=sum(counts.values()) if indexed else None,
            library="rosbag 2.0",
        )

    # -- reading -----------------------------------------------------------------------------

    def _splittable(self) -> bool:
        return self._indexed

    def _segments(self, selected: Sequence[Connection]) -> list[Segment]:
        conns = {conn.id: conn for conn in selected}
        return [
            Segment(chunk.start_ns, chunk.end_ns, (chunk.pos,), self._loader(chunk, conns),
                    size_bytes=chunk.data_len)
            for chunk in self._chunks
            if not conns.keys().isdisjoint(chunk.counts)
        ]

    def _loader(self, chunk: _Chunk, conns: dict[int, Connection]) -> Callable[[], Iterator[RawMessage]]:
        def load() -> Iterator[RawMessage]:
            return self._load(chunk, conns)
        return load

    def _load(self, chunk: _Chunk, conns: dict[int, Connection]) -> Iterator[RawMessage]:
        try:
            records, complete, problem = self._chunk_records(chunk)
        except (*_PARSE_ERRORS, *_CODEC_ERRORS) as err:
            self.health.damage(f"chunk at offset {chunk.pos} unreadable ({type(err).__name__}: {err})")
            return
        found, intact = _scan(records, conns, None)
        if not (complete and intact) and chunk.pos not in self._reported:
            self.health.damage(f"{problem}; {len(found)} of its messages read" if problem else
                               f"chunk at offset {chunk.pos} is cut short or damaged; "
                               f"{len(found)} of its messages read")
        if any(found[i][0] > found[i + 1][0] for i in range(len(found) - 1)):
            found.sort(key=itemgetter(0))
        view = memoryview(records)
        for log_time, conn, start, end in found:
            yield RawMessage(conns[conn], log_time, view[start:end])

    def _release(self) -> None:
        self._file.close()
