"""io: open a bag of any format, list its connections, iterate raw messages in time order.

The format is sniffed from magic bytes, never from the suffix (:func:`sniff_format`);
:func:`open_bag` picks the reader from :data:`READERS`; :func:`find_bags` expands command-line
paths. Readers yield :class:`RawMessage` with ``memoryview`` payloads in log-time order and record
damage in their :class:`Health` instead of raising. Payloads are not decoded here.
"""

from workbench.io.bag import READERS, open_bag
from workbench.io.discover import BAG_SUFFIXES, find_bags
from workbench.io.names import normalize_msgtype
from workbench.io.reader import BagReader
from workbench.io.sniff import sniff_format
from workbench.io.types import (
    READABLE_ENCODINGS,
    BagFormat,
    BagSummary,
    ChunkRange,
    Connection,
    Health,
    RawMessage,
)

__all__ = [
    "BAG_SUFFIXES",
    "READABLE_ENCODINGS",
    "READERS",
    "BagFormat",
    "BagReader",
    "BagSummary",
    "ChunkRange",
    "Connection",
    "Health",
    "RawMessage",
    "find_bags",
    "normalize_msgtype",
    "open_bag",
    "sniff_format",
]
