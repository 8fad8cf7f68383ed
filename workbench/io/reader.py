"""The interface every bag reader offers: summary, connections, health and raw messages in time order.

A bag can also be cut into :class:`ChunkRange` parts that separate tasks read by themselves
(:meth:`BagReader.chunk_ranges`, then ``messages(chunk_range=...)``). The idea is ros_hadoop's
``RosbagInputFormat`` (github.com/valtech/ros_hadoop), which splits one ROS 1 bag into Hadoop/Spark
input splits by the chunk-info records of its index; here the same cut serves ROS 1 chunk indexes,
MCAP chunk indexes and the storage files of a split rosbag2 bag.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from types import TracebackType
from typing import Self

from workbench.core.errors import BagError
from workbench.io.timeline import Segment, in_time_order, overlap_groups
from workbench.io.types import BagSummary, ChunkRange, Connection, Health, RawMessage

__all__ = ["BagReader"]


class BagReader(ABC):
    """An open bag: what it says about itself and its messages, in log-time order.

    Readers are context managers and are open once constructed; :meth:`close` releases files and
    temporary directories. Damage found while reading never raises: it is recorded in :attr:`health`
    and reading goes on as far as the data allows.

    Attributes:
        summary: what the bag says about itself (index, metadata or summary section).
        connections: every topic stream, readable or not (see :attr:`Connection.readable`).
        health: warnings and damage found so far; ``health.n_read`` counts the messages yielded.
    """

    summary: BagSummary
    connections: tuple[Connection, ...]
    health: Health

    def __init__(self, path: Path) -> None:
        self.path = path
        self.health = Health()
        self.connections = ()
        self._closed = False

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Release the files held by the reader; safe to call twice."""
        if not self._closed:
            self._closed = True
            self._release()

    @abstractmethod
    def _release(self) -> None:
        """Close files and remove temporary data."""

    @abstractmethod
    def _segments(self, selected: Sequence[Connection]) -> list[Segment]:
        """The segments (chunks, storage files) holding messages of ``selected`` (all from this bag);
        a segment's ``rank`` must not depend on ``selected``."""

    def _splittable(self) -> bool:
        """Whether the bag has an index its segments come from (see :meth:`chunk_ranges`)."""
        return False

    def _read(self, selected: Sequence[Connection],
              keys: frozenset[tuple[int, ...]] | None) -> Iterator[RawMessage]:
        """Yield the messages of ``selected`` (non-empty, all from this bag) in log-time order, only
        those of the segments ranked in ``keys`` unless it is None."""
        segments = self._segments(selected)
        if keys is not None:
            segments = [s for s in segments if s.rank in keys]
        return in_time_order(segments)

    def chunk_ranges(self, target_bytes: int) -> tuple[ChunkRange, ...]:
        """Cut the bag into ranges of whole segments of about ``target_bytes`` each, in log-time order.

        Ranges are made of whole overlap groups (:func:`workbench.io.timeline.overlap_groups`): chunks
        whose log times interleave stay together, so reading the ranges one after the other gives
        exactly the messages, and the order, of one read of the whole bag. A range is closed once it
        holds at least ``target_bytes``. One range (``whole``) when ``target_bytes`` is 0 or less,
        when the bag is no larger than that, or when the bag has no index to cut by (a ROS 1 bag or
        MCAP file read by scanning because its index or summary is missing or damaged, a single
        sqlite3 file, a file-compressed rosbag2 bag): such a bag is read by one task as before.
        """
        segments = self._segments(self.connections) if self.connections else []
        total = sum(s.size_bytes for s in segments)
        start = min((s.start_ns for s in segments), default=None)
        end = max((s.end_ns for s in segments), default=None)
        whole = (ChunkRange(0, 1, None, total, start, end),)
        if target_bytes <= 0 or total <= target_bytes or not self._splittable():
            return whole
        parts: list[list[Segment]] = []
        size = 0
        for group in overlap_groups(segments):
            if not parts or size >= target_bytes:
                parts.append([])
                size = 0
            parts[-1].extend(group)
            size += sum(s.size_bytes for s in group)
        if len(parts) < 2:
            return whole
        return tuple(
            ChunkRange(i, len(parts), tuple(s.rank for s in part), sum(s.size_bytes for s in part),
                       min(s.start_ns for s in part), max(s.end_ns for s in part))
            for i, part in enumerate(parts)
        )

    def messages(self, connections: Iterable[Connection] | None = None, *,
                 chunk_range: ChunkRange | None = None) -> Iterator[RawMessage]:
        """Yield raw messages in log-time order.

        Args:
            connections: the connections to read (from :attr:`connections`). ``None`` reads every
                readable connection; connections with an unsupported encoding are then skipped with a
                health warning. Naming such a connection explicitly yields its raw payloads anyway.
            chunk_range: only the messages of this range (from :meth:`chunk_ranges` of this bag);
                ``None`` or a ``whole`` range reads the whole bag.

        Yields:
            :class:`RawMessage` with ``data`` a :class:`memoryview` of the stored payload.

        Raises:
            BagError: the reader is closed, or a connection does not belong to this bag.
        """
        if self._closed:
            msg = f"{self.path}: reader is closed"
            raise BagError(msg)
        selected = self._select(connections)
        if not selected:
            return iter(())
        keys = None if chunk_range is None or chunk_range.keys is None else frozenset(chunk_range.keys)
        return self._counted(self._read(selected, keys))

    def _select(self, connections: Iterable[Connection] | None) -> list[Connection]:
        if connections is None:
            selected = []
            for conn in self.connections:
                if conn.readable:
                    selected.append(conn)
                else:
                    self.health.warn(f"topic {conn.topic}: unsupported encoding {conn.encoding!r}, skipped")
            return selected
        known = set(self.connections)
        selected = []
        seen: set[int] = set()
        for conn in connections:
            if conn not in known:
                msg = f"{self.path}: connection {conn.topic!r} (id {conn.id}) does not belong to this bag"
                raise BagError(msg)
            if conn.id not in seen:
                seen.add(conn.id)
                selected.append(conn)
        return selected

    def _counted(self, messages: Iterator[RawMessage]) -> Iterator[RawMessage]:
        health = self.health
        latest = -(2**63)
        for message in messages:
            if message.log_time_ns < latest:
                health.warn("messages out of log-time order: the bag's index times are inconsistent")
            else:
                latest = message.log_time_ns
            health.n_read += 1
            yield message
