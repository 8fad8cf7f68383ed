"""Segments are merged into one log-time order, overlapping or not."""

from __future__ import annotations

from collections.abc import Iterator

from workbench.io.timeline import Segment, in_time_order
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
