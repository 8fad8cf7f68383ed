"""Putting messages from many chunks and files into one log-time order.

A :class:`Segment` is a run of messages (a ROS 1 chunk, an MCAP chunk, a sqlite3 storage file) whose
log times lie in ``[start_ns, end_ns]`` and which its ``load`` yields already sorted. Segments that
do not overlap in time are read one after the other; overlapping ones are merged with
:func:`heapq.merge`, so only the segments of one overlap group are held in memory at a time.
Equal log times keep the order of the segments sorted by ``(start_ns, rank)``, then their own order.

Segments that split their ``load`` into a ``fetch`` (read and decompress: system calls and codecs
that release the GIL) are fetched by a helper thread up to :data:`PREFETCH` segments ahead, so
reading the next chunk overlaps with decoding the current one on a second core.
"""

from __future__ import annotations

import heapq
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from operator import attrgetter
from typing import Final

from workbench.io.types import RawMessage

__all__ = ["PREFETCH", "Loader", "Segment", "in_time_order", "overlap_groups"]

_LOG_TIME = attrgetter("log_time_ns")

PREFETCH: Final = 2
"""Segments fetched ahead of the one being read (bounds the extra memory to two chunks)."""

Loader = Callable[[], Iterator[RawMessage]]
"""Yields a segment's messages in log-time order; records damage instead of raising."""


@dataclass(frozen=True, slots=True)
class Segment:
    """Messages with log times in ``[start_ns, end_ns]`` (both inclusive), yielded sorted by ``load``.

    ``load`` must not raise for damaged data: it records the damage and stops early instead.
    ``fetch``, when given, is the first part of ``load`` and returns the rest: ``fetch()()`` yields
    what ``load()`` yields. It may run in another thread ahead of time, so it must only read (no
    health records, no shared state; problems are reported by the loader it returns).
    ``rank`` also names the segment within its bag (a chunk range lists the ranks it holds);
    ``size_bytes`` is what it occupies in the file (to cut a bag into ranges of about a size).
    """

    start_ns: int
    end_ns: int
    rank: tuple[int, ...]
    load: Loader
    fetch: Callable[[], Loader] | None = None
    size_bytes: int = 0


def _drain(loaders: list[Loader]) -> Iterator[RawMessage]:
    if len(loaders) == 1:
        return loaders[0]()
    return heapq.merge(*(load() for load in loaders), key=_LOG_TIME)


def overlap_groups(segments: Iterable[Segment]) -> list[list[Segment]]:
    """Sorted segments cut into groups that overlap in time (consecutive groups do not).

    Every log time of a group is at most every log time of the next one, so reading the groups one
    after the other gives the same order as reading them all at once; leaving segments out (fewer
    connections read) only cuts groups finer, never joins two."""
    groups: list[list[Segment]] = []
    group_end = 0
    for segment in sorted(segments, key=lambda s: (s.start_ns, s.rank)):
        if groups and segment.start_ns < group_end:
            groups[-1].append(segment)
            group_end = max(group_end, segment.end_ns)
        else:
            groups.append([segment])
            group_end = segment.end_ns
    return groups


def in_time_order(segments: Iterable[Segment]) -> Iterator[RawMessage]:
    """Yield the messages of all ``segments`` in log-time order."""
    groups = overlap_groups(segments)
    if sum(1 for group in groups for s in group if s.fetch is not None) < 2:
        for group in groups:
            yield from _drain([s.load for s in group])
        return
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="workbench-prefetch")
    try:
        ahead: deque[Future[Loader] | Loader] = deque()
        queue = iter([s for group in groups for s in group])

        def top_up(size: int) -> None:
            while len(ahead) < size:
                segment = next(queue, None)
                if segment is None:
                    return
                ahead.append(segment.load if segment.fetch is None else pool.submit(segment.fetch))

        for group in groups:
            loaders: list[Loader] = []
            for _ in group:
                top_up(1)
                item = ahead.popleft()
                loaders.append(item.result() if isinstance(item, Future) else item)
            top_up(PREFETCH)  # fetched while this group is read
            yield from _drain(loaders)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
