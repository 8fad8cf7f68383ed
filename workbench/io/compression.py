"""Decompression of chunks and payloads (bz2, lz4 frames, zstd), whole or as far as the data allows."""

from __future__ import annotations

import bz2
from collections.abc import Callable
from typing import TypeAlias

import lz4.frame
import zstandard

__all__ = ["ZSTD_MAGIC", "decompress", "decompress_partial", "zstd_decompress"]

ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"

_PIECE = 1 << 16

Buffer: TypeAlias = bytes | memoryview
"""Compressed or decompressed data: ``bytes``, or a ``memoryview`` of a larger buffer (no copy)."""


def zstd_decompress(data: bytes | memoryview, size: int = 0) -> bytes:
    """Decompress one zstd frame; ``size`` is the expected output size when the frame does not say."""
    try:
        return bytes(zstandard.ZstdDecompressor().decompress(data, max_output_size=size))
    except zstandard.ZstdError:
        # Frames written without a content size: stream them instead.
        return bytes(zstandard.ZstdDecompressor().decompressobj().decompress(bytes(data)))


def _plain(data: Buffer, size: int) -> Buffer:  # noqa: ARG001 - same signature as the codecs
    return data


def _bz2(data: Buffer, size: int) -> Buffer:  # noqa: ARG001
    return bz2.decompress(data)


def _lz4(data: Buffer, size: int) -> Buffer:  # noqa: ARG001
    return bytes(lz4.frame.decompress(data))


_CODECS: dict[str, Callable[[Buffer, int], Buffer]] = {
    "": _plain,
    "none": _plain,
    "bz2": _bz2,
    "lz4": _lz4,
    "zstd": zstd_decompress,
}


def decompress(codec: str, data: Buffer, size: int = 0) -> Buffer:
    """Decompress ``data`` written with ``codec`` ('' / 'none', 'bz2', 'lz4', 'zstd').

    Uncompressed data is returned as it is (a ``memoryview`` stays one: no copy).
    Raises ValueError for an unknown codec and the codec's own error for damaged data.
    """
    try:
        fn = _CODECS[codec]
    except KeyError:
        msg = f"compression {codec!r} is not supported (none, bz2, lz4, zstd)"
        raise ValueError(msg) from None
    return fn(data, size)


class _Stream:
    """A streaming decompressor: ``feed`` returns the output the input so far allows."""

    def __init__(self, codec: str) -> None:
        self._feed: Callable[[Buffer], bytes]
        if codec == "bz2":
            self._feed = bz2.BZ2Decompressor().decompress
        elif codec == "lz4":
            self._feed = lz4.frame.LZ4FrameDecompressor().decompress
        elif codec == "zstd":
            self._feed = zstandard.ZstdDecompressor().decompressobj().decompress
        else:
            msg = f"compression {codec!r} is not supported (none, bz2, lz4, zstd)"
            raise ValueError(msg)

    def feed(self, data: Buffer) -> bytes:
        return bytes(self._feed(data))


def decompress_partial(codec: str, data: Buffer) -> Buffer:
    """Decompress as much of a truncated or damaged ``data`` as possible; never raises for bad data.

    The result is a prefix of what the intact stream would give (possibly empty).
    """
    if codec in {"", "none"}:
        return data
    stream = _Stream(codec)
    out: list[bytes] = []
    for start in range(0, len(data), _PIECE):
        try:
            out.append(stream.feed(data[start : start + _PIECE]))
        except (OSError, ValueError, EOFError, RuntimeError, zstandard.ZstdError):
            break
    return b"".join(out)
