"""ROS 1 bags: every chunk compression, several connections per topic, and damaged bags."""

from __future__ import annotations

from pathlib import Path

import pytest
from bagfiles import ROS1_STORE, in_time_order, sample_messages, write_ros1

from workbench.io import open_bag


def _read(path: Path) -> list[tuple[str, str, int, bytes]]:
    with open_bag(path) as bag:
        return [(m.connection.topic, m.connection.msgtype, m.log_time_ns, bytes(m.data))
                for m in bag.messages()]


@pytest.mark.parametrize("compression", ["none", "bz2", "lz4"])
def test_messages_come_back_identical_and_in_time_order(tmp_path: Path, compression: str) -> None:
    sent = sample_messages(ros1=True)
    bag = write_ros1(tmp_path / "a.bag", sent, compression, chunk_size=300)
    assert _read(bag) == in_time_order(sent)
    with open_bag(bag) as reader:
        assert reader.summary.compression == compression
        assert reader.summary.n_announced == len(sent)
        assert reader.health.warnings == []


def test_connections_carry_normalised_type_definition_and_md5(tmp_path: Path) -> None:
    bag = write_ros1(tmp_path / "a.bag", sample_messages(ros1=True, n=3))
    with open_bag(bag) as reader:
        chatter = next(c for c in reader.connections if c.topic == "/chatter")
    msgdef, md5 = ROS1_STORE.generate_msgdef("std_msgs/msg/String", ros_version=1)
    assert (chatter.msgtype, chatter.encoding) == ("std_msgs/msg/String", "ros1")
    assert chatter.msgdef_format == "ros1msg"
    assert chatter.msgdef == msgdef
    assert chatter.digest == md5
    assert chatter.n_announced == 3


def test_a_payload_is_a_memoryview(tmp_path: Path) -> None:
    bag = write_ros1(tmp_path / "a.bag", sample_messages(ros1=True, n=1))
    with open_bag(bag) as reader:
        assert all(isinstance(m.data, memoryview) for m in reader.messages())


def test_reading_one_topic_yields_only_its_messages(tmp_path: Path) -> None:
    sent = sample_messages(ros1=True)
    bag = write_ros1(tmp_path / "a.bag", sent, chunk_size=200)
    with open_bag(bag) as reader:
        count = [c for c in reader.connections if c.topic == "/count"]
        got = [(m.log_time_ns, bytes(m.data)) for m in reader.messages(count)]
    ordered = sorted(sent, key=lambda s: s.log_time_ns)
    assert got == [(s.log_time_ns, s.data) for s in ordered if s.topic == "/count"]


def test_a_truncated_bag_yields_what_is_there_and_says_it_is_damaged(tmp_path: Path) -> None:
    sent = sample_messages(ros1=True, n=200)
    whole = write_ros1(tmp_path / "whole.bag", sent, "lz4", chunk_size=2000)
    data = whole.read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: len(data) // 2])
    got = _read(cut)
    with open_bag(cut) as reader:
        list(reader.messages())
        assert reader.health.damaged
        assert any("recovered" in w and "messages" in w for w in reader.health.warnings)
        assert reader.summary.n_announced is None
    expected = in_time_order(sent)
    assert 0 < len(got) < len(expected)
    assert set(got) <= set(expected)
    assert [g[2] for g in got] == sorted(g[2] for g in got)


def test_an_unindexed_bag_is_read_in_full_by_scanning(tmp_path: Path) -> None:
    sent = sample_messages(ros1=True, n=100)
    bag = write_ros1(tmp_path / "a.bag", sent, "bz2", chunk_size=1000)
    raw = bytearray(bag.read_bytes())
    at = raw.index(b"index_pos=") + len(b"index_pos=")
    raw[at : at + 8] = bytes(8)
    unindexed = tmp_path / "unindexed.bag"
    unindexed.write_bytes(bytes(raw))
    assert _read(unindexed) == in_time_order(sent)
    with open_bag(unindexed) as reader:
        assert reader.health.damaged
        assert any(f"recovered {len(sent)} messages" in w for w in reader.health.warnings)
        assert {c.topic for c in reader.connections} == {"/chatter", "/count"}


def test_a_second_connection_on_a_topic_is_its_own_connection(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Writer

    sent = sample_messages(ros1=True, n=4)
    path = tmp_path / "two.bag"
    with Writer(path) as writer:
        first = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=ROS1_STORE, callerid="/a")
        second = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=ROS1_STORE, callerid="/b")
        strings = [s for s in sent if s.topic == "/chatter"]
        for i, s in enumerate(strings):
            writer.write(first if i % 2 else second, s.log_time_ns, s.data)
    with open_bag(path) as reader:
        assert [c.topic for c in reader.connections] == ["/chatter", "/chatter"]
        ids = [m.connection.id for m in reader.messages()]
    assert len(set(ids)) == 2
    assert len(ids) == len(strings)
