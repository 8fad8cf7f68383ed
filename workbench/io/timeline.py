"""Putting messages from many chunks and files into one log-time order.

A :class:`Segment` is a run of messages (a ROS 1 chunk, an MCAP chunk, a sqlite3 storage file) whose
log times lie in ``[start_ns, end_ns]`` and which its ``load`` yields already sorted. Segments that
do not overlap in time are read one after the other; overlapping ones are merged with
:func:`heapq.merge`, so only the segments of one overlap group are held in memory at a time.
Equal log times keep the order of the segments sorted by ``(start_ns, rank)``, then their own order.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from operator import attrgetter

from workbench.io.types import RawMessage

__all__ = ["Segment", "in_time_order"]

_LOG_TIME = attrgetter("log_time_ns")


@dataclass(frozen=True, slots=True)
class Segment:
    """Messages with log times in ``[start_ns, end_ns]`` (both inclusive), yielded sorted by ``load``.

    ``load`` must not raise for damaged data: it records the damage and stops early instead.
    """

    start_ns: int
    end_ns: int
    rank: tuple[int, ...]
    load: Callable[[], Iterator[RawMessage]]


def _drain(group: list[Segment]) -> Iterator[RawMessage]:
    if len(group) == 1:
        return group[0].load()
    return heapq.merge(*(segment.load() for segment in group), key=_LOG_TIME)


def in_time_order(segments: Iterable[Segment]) -> Iterator[RawMessage]:
    """Yield the messages of all ``segments`` in log-time order."""
    group: list[Segment] = []
    group_end = 0
    for segment in sorted(segments, key=lambda s: (s.start_ns, s.rank)):
        if group and segment.start_ns >= group_end:
            yield from _drain(group)
            group = []
        group_end = max(group_end, segment.end_ns) if group else segment.end_ns
        group.append(segment)
    if group:
        yield from _drain(group)
