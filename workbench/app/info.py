"""The info use case: what a bag holds, like ``rosbag info``, without touching any store.

:func:`bag_info` describes one bag; :func:`describe_bags` every bag found under some paths, where
a bag that cannot be read is a :class:`BagFailure` (its message) and the others are still described.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from workbench.app.outcome import Outcome
from workbench.core import UsageError, WorkbenchError
from workbench.decode import MessageTypes
from workbench.io import BagSummary, find_bags, open_bag

__all__ = ["BagFailure", "BagInfo", "BagsReport", "TopicInfo", "bag_info", "describe_bags", "iso_utc"]


def iso_utc(time_ns: int | None) -> str | None:
    """``time_ns`` (integer ns since the Unix epoch) as ISO 8601 UTC to the nanosecond, e.g.
    ``2023-11-14T22:13:20.000000000Z``; ``None`` for ``None``."""
    if time_ns is None:
        return None
    seconds, nanos = divmod(time_ns, 1_000_000_000)
    return f"{datetime.fromtimestamp(seconds, UTC):%Y-%m-%dT%H:%M:%S}.{nanos:09d}Z"


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag: type, message count, mean rate and whether it can be decoded."""

    topic: str
    msgtype: str
    n_messages: int
    rate_hz: float | None
    n_connections: int
    decodable: bool
    note: str = ""


@dataclass(frozen=True)
class BagInfo:
    """Summary, topics and health of one bag input."""

    summary: BagSummary
    topics: tuple[TopicInfo, ...]
    n_messages: int
    health: str
    warnings: tuple[str, ...]

    @property
    def duration_s(self) -> float:
        s = self.summary
        if s.start_ns is None or s.end_ns is None:
            return 0.0
        return (s.end_ns - s.start_ns) / 1e9

    @property
    def start_utc(self) -> str | None:
        """The first message's time as ISO 8601 UTC (``None`` for a bag without messages)."""
        return iso_utc(self.summary.start_ns)

    @property
    def end_utc(self) -> str | None:
        """The last message's time as ISO 8601 UTC (``None`` for a bag without messages)."""
        return iso_utc(self.summary.end_ns)

    def as_dict(self) -> dict[str, Any]:
        """Plain data (the objects of ``workbench info --json``)."""
        s = self.summary
        return {
            "path": str(s.path), "format": s.format, "storage": s.storage, "compression": s.compression,
            "size_bytes": s.size_bytes, "start_ns": s.start_ns, "end_ns": s.end_ns,
            "start_utc": self.start_utc, "end_utc": self.end_utc,
            "duration_s": self.duration_s, "n_messages": self.n_messages, "n_announced": s.n_announced,
            "health": self.health, "warnings": list(self.warnings),
            "topics": [{"topic": t.topic, "msgtype": t.msgtype, "n_messages": t.n_messages,
                        "rate_hz": t.rate_hz, "connections": t.n_connections, "decodable": t.decodable,
                        "note": t.note} for t in self.topics],
        }


@dataclass(frozen=True)
class BagFailure:
    """A bag that could not be described, and why."""

    path: Path
    message: str


@dataclass(frozen=True)
class BagsReport:
    """Every bag found, described or failed, in the order found."""

    entries: tuple[BagInfo | BagFailure, ...]

    @property
    def infos(self) -> tuple[BagInfo, ...]:
        """The bags that could be described."""
        return tuple(e for e in self.entries if isinstance(e, BagInfo))

    @property
    def outcome(self) -> Outcome:
        """``failed`` when a bag could not be read, ``partial`` when one is damaged, else ``ok``."""
        if any(isinstance(e, BagFailure) for e in self.entries):
            return "failed"
        return "partial" if any(e.health == "damaged" for e in self.infos) else "ok"


def bag_info(path: Path, *, count: bool = True) -> BagInfo:
    """Describe one bag. With ``count`` the messages are counted by reading them (exact even when
    the index is missing or wrong); otherwise the announced counts are used."""
    with open_bag(path) as reader:
        connections = reader.connections
        types = MessageTypes(connections)
        counts: dict[int, int] = {}
        first: dict[str, int] = {}
        last: dict[str, int] = {}
        if count:
            for msg in reader.messages():
                cid = msg.connection.id
                counts[cid] = counts.get(cid, 0) + 1
                t = msg.connection.topic
                first.setdefault(t, msg.log_time_ns)
                last[t] = msg.log_time_ns
        else:
            counts = {c.id: c.n_announced or 0 for c in connections}
        topics: dict[str, list[int]] = {}
        for con in connections:
            topics.setdefault(con.topic, []).append(con.id)
        infos = []
        for topic, ids in sorted(topics.items()):
            cons = [c for c in connections if c.id in ids]
            n = sum(counts.get(i, 0) for i in ids)
            rate = None
            if topic in first and n > 1 and last[topic] > first[topic]:
                rate = (n - 1) / ((last[topic] - first[topic]) / 1e9)
            bad = [types.undecodable[i] for i in ids if i in types.undecodable]
            infos.append(TopicInfo(topic, cons[0].msgtype, n, rate, len(ids), not bad,
                                   bad[0] if bad else ""))
        health = reader.health
        status = "damaged" if health.damaged else ("warnings" if health.warnings else "ok")
        return BagInfo(reader.summary, tuple(infos), sum(counts.values()), status,
                       tuple(health.warnings))


def describe_bags(paths: Sequence[Path], *, count: bool = True,
                  on_bag: Callable[[BagInfo | BagFailure], None] | None = None) -> BagsReport:
    """Describe every bag found under ``paths`` (see :func:`workbench.io.find_bags`); ``on_bag`` hears
    each as it is done. One bag's :class:`~workbench.core.WorkbenchError` costs that bag only.

    Raises:
        UsageError: no bag was found (the same error as ``workbench ingest``'s).
    """
    bags = find_bags(list(paths))
    if not bags:
        raise UsageError("no bag files found in " + ", ".join(map(str, paths)))
    entries: list[BagInfo | BagFailure] = []
    for bag in bags:
        entry: BagInfo | BagFailure
        try:
            entry = bag_info(bag, count=count)
        except WorkbenchError as err:
            entry = BagFailure(bag, str(err))
        entries.append(entry)
        if on_bag is not None:
            on_bag(entry)
    return BagsReport(tuple(entries))
