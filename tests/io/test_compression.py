"""Decompression is bounded: declared sizes are enforced for every codec, and a ceiling holds when
nothing is declared; damaged data still gives the prefix it can."""

from __future__ import annotations

import bz2
import os

import lz4.frame
import pytest
import zstandard
from bombs import MB, compressed

from workbench.core.errors import BagError
from workbench.io import compression
from workbench.io.compression import decompress, decompress_partial, zstd_decompress

PAYLOAD = os.urandom(700_000) + bytes(300_000) + os.urandom(200_000)


def _streamed_zstd(data: bytes) -> bytes:
    cobj = zstandard.ZstdCompressor().compressobj()
    return cobj.compress(data) + cobj.flush()


ENCODED = {
    "zstd": zstandard.ZstdCompressor().compress(PAYLOAD),
    "zstd-streamed": _streamed_zstd(PAYLOAD),
    "lz4": lz4.frame.compress(PAYLOAD),
    "bz2": bz2.compress(PAYLOAD),
    "bz2-two-streams": bz2.compress(PAYLOAD[:1000]) + bz2.compress(PAYLOAD[1000:]),
}


def _codec(name: str) -> str:
    return name.split("-", maxsplit=1)[0]


@pytest.mark.parametrize("name", ENCODED)
@pytest.mark.parametrize("as_view", [False, True])
def test_every_codec_gives_back_the_data_with_or_without_a_declared_size(name: str, as_view: bool) -> None:
    data = memoryview(ENCODED[name]) if as_view else ENCODED[name]
    assert decompress(_codec(name), data, len(PAYLOAD)) == PAYLOAD
    assert decompress(_codec(name), data) == PAYLOAD
    assert decompress_partial(_codec(name), data, len(PAYLOAD)) == PAYLOAD


@pytest.mark.parametrize("name", ENCODED)
@pytest.mark.parametrize("declared", [len(PAYLOAD) - 1, 10])
def test_output_past_the_declared_size_is_refused_and_the_partial_read_stops_at_it(name: str,
                                                                                  declared: int) -> None:
    with pytest.raises(BagError, match=f"inflates past its declared {declared} bytes|"
                                       r"inflates past its declared 1\.1 MiB"):
        decompress(_codec(name), ENCODED[name], declared)
    assert decompress_partial(_codec(name), ENCODED[name], declared) == PAYLOAD[:declared]


@pytest.mark.parametrize("name", ENCODED)
def test_the_ceiling_holds_when_nothing_is_declared(name: str) -> None:
    with pytest.raises(BagError, match=r"(more than|past) the 1000 bytes limit"):
        decompress(_codec(name), ENCODED[name], limit=1000)
    assert decompress_partial(_codec(name), ENCODED[name], limit=1000) == PAYLOAD[:1000]


@pytest.mark.parametrize("codec", ["zstd", "lz4", "bz2"])
def test_a_declared_size_above_the_ceiling_is_refused_before_decompressing(codec: str) -> None:
    data = ENCODED[codec]
    with pytest.raises(BagError, match=r"declares 400\.0 MiB uncompressed, more than the 256\.0 MiB limit "
                                       r"\(raise it with WORKBENCH_MAX_DECOMPRESSED_MIB"):
        decompress(codec, data, 400 * MB)
    assert decompress_partial(codec, data, 400 * MB) == b""


def test_the_default_ceiling_is_read_at_call_time(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(compression, "MAX_DECOMPRESSED_BYTES", 4096)
    with pytest.raises(BagError, match="4096 bytes limit"):
        zstd_decompress(ENCODED["zstd-streamed"])


@pytest.mark.parametrize("codec", ["zstd", "lz4", "bz2"])
def test_a_bomb_is_stopped_one_byte_past_its_bound(codec: str) -> None:
    bomb = compressed(codec, b"head", 300 * MB, content_size=False)
    with pytest.raises(BagError, match="inflates past its declared 4 bytes"):
        decompress(codec, bomb, 4)
    with pytest.raises(BagError, match=r"past the 8\.0 MiB limit"):
        decompress(codec, bomb, limit=8 * MB)
    assert decompress_partial(codec, bomb, 4) == b"head"


@pytest.mark.parametrize("name", ENCODED)
def test_cut_short_data_gives_a_prefix_and_never_raises(name: str) -> None:
    cut = ENCODED[name][: len(ENCODED[name]) // 2]
    prefix = decompress_partial(_codec(name), cut, len(PAYLOAD))
    assert PAYLOAD.startswith(bytes(prefix))
    assert decompress_partial(_codec(name), b"not compressed at all", 100) == b""


def test_uncompressed_data_is_not_copied() -> None:
    view = memoryview(PAYLOAD)
    assert decompress("none", view, 10) is view
    assert decompress("", view) is view


def test_an_unknown_codec_is_a_value_error() -> None:
    with pytest.raises(ValueError, match="'brotli' is not supported"):
        decompress("brotli", b"x")
    with pytest.raises(ValueError, match="'brotli' is not supported"):
        decompress_partial("brotli", b"x")
