"""Plain types shared by every bag reader: connections, raw messages, summaries and file health."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

__all__ = ["READABLE_ENCODINGS", "BagFormat", "BagSummary", "ChunkRange", "Connection", "Health",
           "RawMessage"]

BagFormat = Literal["ros1", "ros2-sqlite3", "ros2-mcap", "mcap"]
"""``ros1``: rosbag v2.0 file; ``ros2-sqlite3`` / ``ros2-mcap``: rosbag2 storage (directory with
metadata.yaml, or a bare storage file); ``mcap``: an MCAP file not written by rosbag2."""

READABLE_ENCODINGS: frozenset[str] = frozenset({"cdr", "ros1"})
"""Payload serialisations the workbench can decode; connections with another encoding are listed but
skipped unless asked for explicitly."""


@dataclass(frozen=True, slots=True)
class Connection:
    """One topic stream in a bag (a bag may have several connections per topic).

    ``msgtype`` is normalised to ``pkg/msg/Type`` for ROS 1 and ROS 2 alike. ``encoding`` is the
    payload serialisation: ``"ros1"`` or ``"cdr"``. ``msgdef`` is the message definition embedded in
    the bag (empty when the bag carries none) in ``msgdef_format`` (``"ros1msg"``, ``"ros2msg"``,
    ``"ros2idl"`` or ``""``). ``n_announced`` is the count the bag's index or metadata promises
    (``None`` when the bag does not say).
    """

    id: int
    topic: str
    msgtype: str
    encoding: str
    msgdef: str = ""
    msgdef_format: str = ""
    digest: str = ""
    n_announced: int | None = None

    @property
    def readable(self) -> bool:
        """Whether the payload encoding is one the workbench decodes (``cdr`` or ``ros1``)."""
        return self.encoding in READABLE_ENCODINGS


@dataclass(frozen=True, slots=True)
class RawMessage:
    """One message as stored: its connection, log time (integer ns) and serialised payload."""

    connection: Connection
    log_time_ns: int
    data: memoryview | bytes


@dataclass(slots=True)
class Health:
    """What went wrong while reading one input, filled in as reading goes on.

    ``damaged`` means the file could only be read in part (exit status 3 territory); ``warnings``
    are one-line, human-readable notes (skipped topics, metadata that disagrees with storage, ...).
    """

    warnings: list[str] = field(default_factory=list)
    damaged: bool = False
    n_read: int = 0

    def warn(self, message: str) -> None:
        if message not in self.warnings:
            self.warnings.append(message)

    def damage(self, message: str) -> None:
        self.damaged = True
        self.warn(message)


@dataclass(frozen=True, slots=True)
class BagSummary:
    """What a bag says about itself before it is read (from its index or metadata)."""

    path: Path
    format: BagFormat
    storage: str
    compression: str
    files: tuple[Path, ...]
    size_bytes: int
    start_ns: int | None
    end_ns: int | None
    n_announced: int | None
    library: str = ""


@dataclass(frozen=True, slots=True)
class ChunkRange:
    """A part of one bag that a task can read by itself: whole chunks (ROS 1, MCAP) or storage files.

    ``index`` of ``count`` ranges, in log-time order: every log time in range ``i`` is at most every
    log time in range ``i + 1``, so reading the ranges one after the other yields the bag's messages
    in the order a whole-bag read does, each exactly once. ``keys`` are the ranks of the reader's
    segments (:class:`workbench.io.timeline.Segment`) in the range, ``None`` for the whole bag;
    ``size_bytes`` is what those segments occupy in the file(s); ``start_ns`` / ``end_ns`` bound
    their log times (``None`` for an empty bag). Plain data: it pickles, to be sent to a worker.
    """

    index: int
    count: int
    keys: tuple[tuple[int, ...], ...] | None
    size_bytes: int
    start_ns: int | None
    end_ns: int | None

    @property
    def whole(self) -> bool:
        """Whether this range is the whole bag (the bag was not split)."""
        return self.keys is None
