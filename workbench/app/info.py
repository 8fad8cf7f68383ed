"""The info use case: what a bag holds, like ``rosbag info``, without touching any store."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from workbench.decode import MessageTypes
from workbench.io import BagSummary, open_bag

__all__ = ["BagInfo", "TopicInfo", "bag_info"]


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
