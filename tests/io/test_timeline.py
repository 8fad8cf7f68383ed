"""Segments are merged into one log-time order, overlapping or not."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator

from workbench.io.timeline import PREFETCH, Segment, in_time_order
from workbench.io.types import Connection, RawMessage

CONN = Connection(1, "/t", "std_msgs/msg/Int32", "cdr")


def _segment(times: list[int], rank: int, loaded: list[int]) -> Segment:
    def load() -> Iterator[RawMessage]:
        loaded.append(rank)
        return iter([RawMessage(CONN, t, memoryview(bytes([rank]))) for t in times])
    return Segment(min(times), max(times), (rank,), load)


def test_overlapping_segments_are_merged_by_log_time() -> None:
    loaded: list[int] = []
    out = list(in_time_order([_segment([5, 7, 9], 1, loaded), _segment([1, 6, 8], 2, loaded)]))
    assert [m.log_time_ns for m in out] == [1, 5, 6, 7, 8, 9]


def test_segments_out_of_file_order_come_out_in_time_order_and_load_one_at_a_time() -> None:
    loaded: list[int] = []
    segments = [_segment([20, 30], 1, loaded), _segment([0, 10], 2, loaded), _segment([40], 3, loaded)]
    times = []
    for message in in_time_order(segments):
        times.append(message.log_time_ns)
        assert len(loaded) <= len(times)
    assert times == [0, 10, 20, 30, 40]


def test_equal_times_keep_segment_order() -> None:
    loaded: list[int] = []
    out = list(in_time_order([_segment([3, 3], 1, loaded), _segment([3], 2, loaded)]))
    assert [bytes(m.data)[0] for m in out] == [1, 1, 2]


def _fetched_segment(times: list[int], rank: int, fetched: list[tuple[int, str]]) -> Segment:
    def load() -> Iterator[RawMessage]:
        return iter([RawMessage(CONN, t, memoryview(bytes([rank]))) for t in times])

    def fetch() -> Callable[[], Iterator[RawMessage]]:
        fetched.append((rank, threading.current_thread().name))
        return load
    return Segment(min(times), max(times), (rank,), load, fetch)


def test_segments_that_can_be_fetched_ahead_give_the_same_order_as_plain_loading() -> None:
    spans = [[20, 30], [0, 10], [40], [25, 45, 46], [50, 51], [50], [60, 70], [80]]
    plain = [(m.log_time_ns, bytes(m.data)[0]) for m in
             in_time_order([_segment(times, rank, []) for rank, times in enumerate(spans)])]
    fetched: list[tuple[int, str]] = []
    ahead = [(m.log_time_ns, bytes(m.data)[0]) for m in
             in_time_order([_fetched_segment(times, rank, fetched) for rank, times in enumerate(spans)])]
    assert ahead == plain
    assert sorted(rank for rank, _ in fetched) == list(range(len(spans)))
    assert all(name.startswith("workbench-prefetch") for _, name in fetched)


def test_fetching_ahead_stays_a_few_segments_ahead_of_the_reader() -> None:
    fetched: list[tuple[int, str]] = []
    segments = [_fetched_segment([10 * i, 10 * i + 5], i, fetched) for i in range(12)]
    messages = in_time_order(segments)
    for seen, message in enumerate(messages):
        if seen % 2 == 0:
            time.sleep(0.002)  # let the helper run ahead as far as it may
        assert len(fetched) <= message.log_time_ns // 10 + 1 + PREFETCH
    assert len(fetched) == 12
