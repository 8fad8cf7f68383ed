"""The interface every bag reader offers: summary, connections, health and raw messages in time order."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from types import TracebackType
from typing import Self

from workbench.core.errors import BagError
from workbench.io.types import BagSummary, Connection, Health, RawMessage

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
    def _read(self, selected: Sequence[Connection]) -> Iterator[RawMessage]:
        """Yield the messages of ``selected`` (non-empty, all from this bag) in log-time order."""

    def messages(self, connections: Iterable[Connection] | None = None) -> Iterator[RawMessage]:
        """Yield raw messages in log-time order.

        Args:
            connections: the connections to read (from :attr:`connections`). ``None`` reads every
                readable connection; connections with an unsupported encoding are then skipped with a
                health warning. Naming such a connection explicitly yields its raw payloads anyway.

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
        return self._counted(self._read(selected))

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
