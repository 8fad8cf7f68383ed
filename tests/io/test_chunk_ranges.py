"""A bag cut into chunk ranges: the ranges read one after the other give every message once, in the
whole-bag order; bags without an index to cut by are one range."""

from __future__ import annotations

from pathlib import Path

import pytest
from bagfiles import (
    ROS1_STORE,
    ROS2_STORE,
    Sent,
    _string,
    join_rosbag2,
    sample_messages,
    write_mcap,
    write_ros1,
    write_rosbag2,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from workbench.io import ChunkRange, open_bag


def _messages(path: Path, chunk_range: ChunkRange | None = None) -> list[tuple[str, int, bytes]]:
    with open_bag(path) as reader:
        return [(m.connection.topic, m.log_time_ns, bytes(m.data))
                for m in reader.messages(chunk_range=chunk_range)]


def _ranges(path: Path, target: int) -> tuple[ChunkRange, ...]:
    with open_bag(path) as reader:
        return reader.chunk_ranges(target)


def _big(ros1: bool, n: int, size: int) -> list[Sent]:
    """``sample_messages`` with ``size``-byte padding in each /chatter string (so chunks fill up)."""
    base = sample_messages(ros1, n)
    store = ROS1_STORE if ros1 else ROS2_STORE
    return [Sent(s.topic, s.msgtype, s.log_time_ns, _string(store, f"{i:06d}" + "x" * size, ros1))
            if s.topic == "/chatter" else s for i, s in enumerate(base)]


def _assert_cover(path: Path, target: int) -> tuple[ChunkRange, ...]:
    whole = _messages(path)
    ranges = _ranges(path, target)
    parts = [_messages(path, r) for r in ranges]
    assert [m for part in parts for m in part] == whole  # each message once, in the whole-bag order
    for r, part in zip(ranges, parts, strict=True):
        assert r.count == len(ranges)
        assert all(r.start_ns <= t <= r.end_ns for _, t, _ in part)  # type: ignore[operator]
    return ranges


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(chunk=st.integers(200, 6000), target=st.integers(1, 20_000),
       compression=st.sampled_from(["none", "lz4", "bz2"]))
def test_ros1_chunk_ranges_cover_every_message_once_in_order(tmp_path: Path, chunk: int, target: int,
                                                             compression: str) -> None:
    bag = write_ros1(tmp_path / f"b{chunk}_{target}_{compression}.bag", _big(True, 60, 300), compression,
                     chunk_size=chunk)
    _assert_cover(bag, target)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(chunk=st.integers(200, 6000), target=st.integers(1, 20_000),
       compression=st.sampled_from(["none", "lz4", "zstd"]))
def test_mcap_chunk_ranges_cover_every_message_once_in_order(tmp_path: Path, chunk: int, target: int,
                                                             compression: str) -> None:
    bag = write_mcap(tmp_path / f"b{chunk}_{target}_{compression}.mcap", _big(False, 60, 300),
                     compression=compression, chunk_size=chunk)
    _assert_cover(bag, target)


def test_a_many_chunk_bag_is_cut_into_ranges_of_about_the_target_size(tmp_path: Path) -> None:
    bag = write_ros1(tmp_path / "b.bag", _big(True, 200, 1000), chunk_size=4000)
    ranges = _assert_cover(bag, 20_000)
    assert len(ranges) >= 5
    assert all(r.size_bytes >= 20_000 for r in ranges[:-1])
    assert all(r.size_bytes < 20_000 + 8000 for r in ranges)  # closed at the first chunk past the target
    assert [r.index for r in ranges] == list(range(len(ranges)))
    total = sum(r.size_bytes for r in ranges)
    assert _ranges(bag, 0) == (ChunkRange(0, 1, None, total, ranges[0].start_ns, ranges[-1].end_ns),)
    assert len(_ranges(bag, 10**9)) == 1  # no larger than the target: whole


def test_a_rosbag2_mcap_bag_is_cut_by_its_chunk_indexes(tmp_path: Path) -> None:
    bag = write_rosbag2(tmp_path / "b", _big(False, 200, 20_000), "mcap")
    ranges = _assert_cover(bag, 1 << 20)
    assert len(ranges) >= 2


def _split_rosbag2(tmp_path: Path, storage: str, overlap: bool) -> Path:
    """Two storage files under one metadata.yaml, the second later (or overlapping the first)."""
    first = _big(False, 40, 2000)
    shift = first[5].log_time_ns - first[0].log_time_ns if overlap else 10**12
    second = [Sent(s.topic, s.msgtype, s.log_time_ns + shift, s.data) for s in first]
    return join_rosbag2(tmp_path / "split", [first, second], storage)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_a_split_rosbag2_bag_is_cut_at_least_per_file(tmp_path: Path, storage: str) -> None:
    bag = _split_rosbag2(tmp_path, storage, overlap=False)
    ranges = _assert_cover(bag, 1)
    if storage == "sqlite3":
        assert [r.keys for r in ranges] == [((0,),), ((1,),)]  # one range per storage file
    else:
        assert len(ranges) >= 2


def test_split_files_that_overlap_in_time_stay_in_one_range(tmp_path: Path) -> None:
    bag = _split_rosbag2(tmp_path, "sqlite3", overlap=True)
    assert [r.whole for r in _assert_cover(bag, 1)] == [True]


def test_bags_without_an_index_to_cut_by_are_one_range(tmp_path: Path) -> None:
    sent = _big(False, 60, 2000)
    bags = [
        write_rosbag2(tmp_path / "db3", sent, "sqlite3"),  # one sqlite3 file: one segment
        write_mcap(tmp_path / "unindexed.mcap", sent, summary_complete=False, chunk_size=2000),
        write_mcap(tmp_path / "unchunked.mcap", sent, chunked=False),
    ]
    ros1 = write_ros1(tmp_path / "unindexed.bag", _big(True, 60, 2000), chunk_size=2000)
    data = bytearray(ros1.read_bytes())
    pos = data.index(b"index_pos=") + len(b"index_pos=")
    data[pos:pos + 8] = bytes(8)  # index_pos 0: as a killed `rosbag record` leaves it
    ros1.write_bytes(bytes(data))
    for bag in [*bags, ros1]:
        assert [r.whole for r in _assert_cover(bag, 1)] == [True], bag.name


def test_a_truncated_real_bag_is_one_range_and_unsorted_chunks_are_cut_in_order(realbags: Path) -> None:
    assert [r.whole for r in _ranges(realbags / "ros1-webviz-fixtures/invalid.bag", 1)] == [True]
    _assert_cover(realbags / "ros1-rosbagjs-fixtures/example-unsorted-chunks.bag", 1)
