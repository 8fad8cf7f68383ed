"""Decompression of chunks and payloads (bz2, lz4 frames, zstd), bounded, whole or as far as the data allows.

Every codec inflates incrementally against a bound: the uncompressed size the container declares
(an MCAP chunk's ``uncompressed_size``, a ROS 1 chunk's ``size``, a zstd frame's content size) and
never more than a ceiling, ``limit`` (default :data:`MAX_DECOMPRESSED_BYTES`). Data that declares
more than the ceiling is refused before anything is allocated; data that inflates past its bound is
stopped one byte after it. Both raise :class:`~workbench.core.errors.BagError`, which the readers
report as a damaged chunk (the rest of the file is still read), so a decompression bomb costs at most
the bound, not the memory it asks for. Output buffers start at a size derived from the compressed
size (a declared size is not trusted for that) and grow as real output arrives.
"""

from __future__ import annotations

import bz2
import os
from collections.abc import Callable
from typing import TypeAlias

import lz4.frame
import zstandard

from workbench.core.errors import BagError, UsageError

__all__ = ["LIMIT_ENV", "MAX_DECOMPRESSED_BYTES", "ZSTD_MAGIC", "decompress", "decompress_partial",
           "default_limit", "zstd_decompress"]

ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"

MAX_DECOMPRESSED_BYTES = 256 << 20
"""Default ceiling on the decompressed size of one chunk or payload: 256 MiB.

A chunk holds at least one message, so the largest realistic chunk is the largest message plus
the writer's chunk size (rosbag 768 KiB, MCAP writers 1 MiB): a 1280x720 organised PointCloud2 at
32 bytes a point is 29 MB, a 300k-point cloud 10 MB. 256 MiB leaves close to ten times that."""

_PIECE = 1 << 16
"""Output piece (bytes) of a partial decompression: what a damaged stream loses at most at its end."""

_FIRST_RATIO = 32
"""First output buffer = this many times the compressed size (at least 1 MiB); grown by doubling."""

_FIRST_MIN = 1 << 20

Buffer: TypeAlias = bytes | memoryview
"""Compressed or decompressed data: ``bytes``, or a ``memoryview`` of a larger buffer (no copy)."""

_Read = Callable[[int], bytes]
"""``read(n)``: up to ``n`` more bytes of output, ``b""`` at the end of the stream."""


def _mib(n: int) -> str:
    return f"{n / (1 << 20):.1f} MiB" if n >= 1 << 20 else f"{n} bytes"


LIMIT_ENV = "WORKBENCH_MAX_DECOMPRESSED_MIB"
"""Environment variable that sets the ceiling in MiB for a whole command (worker processes included)."""

_WHERE = f"raise it with {LIMIT_ENV}=N (MiB)"


def default_limit() -> int:
    """The ceiling in force: ``$WORKBENCH_MAX_DECOMPRESSED_MIB`` MiB when set, else
    :data:`MAX_DECOMPRESSED_BYTES` (read at every call, so a test or a caller may change either)."""
    text = os.environ.get(LIMIT_ENV, "").strip()
    if not text:
        return MAX_DECOMPRESSED_BYTES
    try:
        mib = float(text)
    except ValueError:
        mib = -1.0
    if not mib > 0:
        raise UsageError(f"{LIMIT_ENV} must be a positive number of MiB; got {text!r}")
    return int(mib * (1 << 20))


def _bound(codec: str, size: int, limit: int | None) -> int:
    """The output bound: ``size`` when declared (> 0), else the ceiling; BagError when size > ceiling."""
    ceiling = default_limit() if limit is None else limit
    if size > ceiling:
        msg = (f"{codec} data declares {_mib(size)} uncompressed, more than the {_mib(ceiling)} limit "
               f"({_WHERE})")
        raise BagError(msg)
    return size if size > 0 else ceiling


def _overflow(codec: str, size: int, bound: int, frame_size: int = -1) -> BagError:
    if size > 0:
        said = f" (its zstd frame says {_mib(frame_size)})" if frame_size >= 0 else ""
        return BagError(f"{codec} data inflates past its declared {_mib(size)}{said}")
    if frame_size >= 0:
        return BagError(f"zstd frame declares {_mib(frame_size)} uncompressed, more than the {_mib(bound)} "
                        f"limit ({_WHERE})")
    return BagError(f"{codec} data inflates past the {_mib(bound)} limit ({_WHERE})")


def _drain(read: _Read, first: int, bound: int) -> bytes | None:
    """All output of ``read``, or None as soon as it passes ``bound`` bytes (holding at most
    ``bound + 1`` of them: an overflow is never joined into one buffer).

    The first buffer holds ``first`` bytes at most; later ones double what came so far."""
    pieces = [read(min(bound + 1, first))]
    total = len(pieces[0])
    while pieces[-1] and total <= bound:
        piece = read(min(bound + 1 - total, max(total, _FIRST_MIN)))
        if not piece:
            break
        pieces.append(piece)
        total += len(piece)
    if total > bound:
        return None
    return pieces[0] if len(pieces) == 1 else b"".join(pieces)


class _Lz4Reader:
    """One lz4 frame, read out in bounded pieces."""

    def __init__(self, data: Buffer) -> None:
        self._decompressor = lz4.frame.LZ4FrameDecompressor()
        self._data: Buffer = data

    def read(self, n: int) -> bytes:
        d = self._decompressor
        if d.eof:
            return b""
        out = bytes(d.decompress(self._data, max_length=n))
        self._data = b""
        if not out and not d.eof:
            msg = "lz4 frame ends before its end mark"
            raise EOFError(msg)
        return out


class _Bz2Reader:
    """bz2 streams (one or several, concatenated as ``bz2.decompress`` accepts), read in bounded pieces."""

    def __init__(self, data: Buffer) -> None:
        self._decompressor = bz2.BZ2Decompressor()
        self._data: Buffer = data

    def read(self, n: int) -> bytes:
        while True:
            d = self._decompressor
            if d.eof:
                rest = d.unused_data
                if not rest:
                    return b""
                self._decompressor = d = bz2.BZ2Decompressor()
                self._data = rest
            out = d.decompress(self._data, max_length=n)
            self._data = b""
            if out:
                return out
            if not d.eof:
                msg = "bz2 data ended before the end-of-stream marker was reached"
                raise EOFError(msg)


def _zstd_reader(data: Buffer) -> _Read:
    return zstandard.ZstdDecompressor().stream_reader(data, read_across_frames=False).read


def _lz4_reader(data: Buffer) -> _Read:
    return _Lz4Reader(data).read


def _bz2_reader(data: Buffer) -> _Read:
    return _Bz2Reader(data).read


_READERS: dict[str, Callable[[Buffer], _Read]] = {
    "bz2": _bz2_reader, "lz4": _lz4_reader, "zstd": _zstd_reader,
}


def _first(data: Buffer) -> int:
    return max(len(data) * _FIRST_RATIO, _FIRST_MIN)


def zstd_decompress(data: Buffer, size: int = 0, *, limit: int | None = None) -> bytes:
    """Decompress one zstd frame; ``size`` is the declared output size (0: not declared).

    A frame that says its content size is decompressed in one call once that size is within the
    bound (zstd checks the output against it); a frame without one is streamed. Raises BagError
    past the bound (see the module docstring) and ``zstandard.ZstdError`` for damaged data.
    """
    bound = _bound("zstd", size, limit)
    content = zstandard.frame_content_size(data)
    if content > bound:
        raise _overflow("zstd", size, bound, content)
    if content > 0:
        return bytes(zstandard.ZstdDecompressor().decompress(data))
    out = _drain(_zstd_reader(data), _first(data), bound)
    if out is None:
        raise _overflow("zstd", size, bound)
    return out


def _streamed(codec: str) -> Callable[[Buffer, int, int | None], Buffer]:
    reader = _READERS[codec]

    def inflate(data: Buffer, size: int, limit: int | None) -> Buffer:
        bound = _bound(codec, size, limit)
        out = _drain(reader(data), _first(data), bound)
        if out is None:
            raise _overflow(codec, size, bound)
        return out
    return inflate


def _plain(data: Buffer, size: int, limit: int | None) -> Buffer:  # noqa: ARG001 - same signature as the codecs
    return data


def _zstd(data: Buffer, size: int, limit: int | None) -> Buffer:
    return zstd_decompress(data, size, limit=limit)


_CODECS: dict[str, Callable[[Buffer, int, int | None], Buffer]] = {
    "": _plain,
    "none": _plain,
    "bz2": _streamed("bz2"),
    "lz4": _streamed("lz4"),
    "zstd": _zstd,
}


def _unsupported(codec: str) -> ValueError:
    return ValueError(f"compression {codec!r} is not supported (none, bz2, lz4, zstd)")


def decompress(codec: str, data: Buffer, size: int = 0, *, limit: int | None = None) -> Buffer:
    """Decompress ``data`` written with ``codec`` ('' / 'none', 'bz2', 'lz4', 'zstd').

    ``size`` is the uncompressed size the container declares (0: none); ``limit`` the ceiling
    (None: :data:`MAX_DECOMPRESSED_BYTES`). Uncompressed data is returned as it is (a ``memoryview``
    stays one: no copy). Raises BagError when ``size`` exceeds the ceiling or the output would
    exceed ``size`` (or the ceiling when nothing is declared), ValueError for an unknown codec and the
    codec's own error (OSError, EOFError, RuntimeError, ``zstandard.ZstdError``) for damaged data.
    """
    try:
        fn = _CODECS[codec]
    except KeyError:
        raise _unsupported(codec) from None
    return fn(data, size, limit)


def decompress_partial(codec: str, data: Buffer, size: int = 0, *, limit: int | None = None) -> Buffer:
    """Decompress as much of a truncated or damaged ``data`` as possible; never raises for bad data.

    The result is a prefix of what the intact stream would give (possibly empty), at most ``size``
    bytes when declared and never more than the ceiling; nothing when ``size`` exceeds the ceiling.
    """
    if codec in {"", "none"}:
        return data
    if codec not in _READERS:
        raise _unsupported(codec)
    try:
        bound = _bound(codec, size, limit)
    except BagError:
        return b""
    out: list[bytes] = []
    total = 0
    try:
        read = _READERS[codec](data)
        while total < bound:
            piece = read(min(_PIECE, bound - total))
            if not piece:
                break
            out.append(piece)
            total += len(piece)
    except (OSError, ValueError, EOFError, RuntimeError, zstandard.ZstdError):
        pass
    return b"".join(out)
