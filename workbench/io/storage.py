"""The interface of one rosbag2 storage file (sqlite3 database or MCAP file)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from workbench.io.timeline import Segment
from workbench.io.types import Connection, Health

__all__ = ["StorageFile", "StorageTopic"]


@dataclass(frozen=True, slots=True)
class StorageTopic:
    """A topic as one storage file records it.

    ``id`` is the storage's own id (sqlite3 topic id, MCAP channel id); ``encoding`` the payload
    serialisation the storage records (``""`` when it records none); ``n_messages`` the count the
    storage's own index or statistics give (``None`` when unknown without reading).
    """

    id: int
    topic: str
    msgtype: str
    encoding: str
    msgdef: str = ""
    msgdef_format: str = ""
    digest: str = ""
    qos: str = ""
    n_messages: int | None = None


class StorageFile(ABC):
    """One open storage file. Damage found while reading goes to ``health``, never raises."""

    storage: str
    """``"sqlite3"`` or ``"mcap"``."""
    splittable: bool = True
    """Whether the segments come from an index (an MCAP summary's chunk indexes; a sqlite3 file is one
    segment), so that a bag can be cut between them; False for an MCAP file read by walking it."""

    def __init__(self, path: Path, health: Health, shown_path: Path | None = None, *,
                 count: bool = False) -> None:
        """Open ``path`` (shown as ``shown_path`` in messages); ``count`` asks for per-topic counts
        when the storage has to count them (sqlite3 without metadata.yaml)."""
        del count
        self.path = path
        self.shown_path = shown_path or path
        self.health = health
        self.topics: tuple[StorageTopic, ...] = ()
        self.library = ""
        self.compression = "none"

    @abstractmethod
    def time_range(self) -> tuple[int, int, int] | None:
        """(first log time, last log time, message count) as the storage says, None when empty."""

    @abstractmethod
    def segments(self, wanted: Mapping[int, Connection], rank: int) -> list[Segment]:
        """Time-ordered runs of the messages of the storage topics in ``wanted`` (storage id -> the
        bag's connection, which the yielded messages carry). ``rank`` orders this file among others."""

    def first_payload(self) -> bytes | None:
        """The first bytes of some stored payload (to detect per-message compression), None if none."""
        return None

    @abstractmethod
    def close(self) -> None:
        """Release the file."""
