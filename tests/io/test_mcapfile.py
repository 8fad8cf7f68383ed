"""MCAP files from the plain mcap writer: ROS 1 and ROS 2 schemas, every layout, damage."""

from __future__ import annotations

from pathlib import Path

import pytest
from bagfiles import ROS1_STORE, in_time_order, sample_messages, write_mcap

from workbench.io import open_bag


def _read(path: Path) -> list[tuple[str, str, int, bytes]]:
    with open_bag(path) as bag:
        return [(m.connection.topic, m.connection.msgtype, m.log_time_ns, bytes(m.data))
                for m in bag.messages()]


@pytest.mark.parametrize("ros1", [False, True], ids=["ros2msg-cdr", "ros1msg-ros1"])
@pytest.mark.parametrize("compression", ["none", "lz4", "zstd"])
@pytest.mark.parametrize("chunked", [True, False], ids=["chunked", "unchunked"])
@pytest.mark.parametrize("summary_complete", [True, False], ids=["indexed", "no-index"])
def test_messages_come_back_identical_and_in_time_order(tmp_path: Path, ros1: bool, compression: str,
                                                        chunked: bool, summary_complete: bool) -> None:
    sent = sample_messages(ros1=ros1)
    path = write_mcap(tmp_path / "a.mcap", sent, ros1=ros1, compression=compression, chunked=chunked,
                      summary_complete=summary_complete)
    assert _read(path) == in_time_order(sent)
    with open_bag(path) as reader:
        assert reader.summary.format == "mcap"
        assert reader.summary.n_announced == len(sent)
        assert not reader.health.damaged


def test_ros1_schemas_give_ros1_connections_with_definition_and_md5(tmp_path: Path) -> None:
    path = write_mcap(tmp_path / "a.mcap", sample_messages(ros1=True, n=3), ros1=True)
    with open_bag(path) as reader:
        chatter = next(c for c in reader.connections if c.topic == "/chatter")
    msgdef, md5 = ROS1_STORE.generate_msgdef("std_msgs/msg/String", ros_version=1)
    assert (chatter.msgtype, chatter.encoding) == ("std_msgs/msg/String", "ros1")
    assert chatter.msgdef_format == "ros1msg"
    assert (chatter.msgdef, chatter.digest) == (msgdef, md5)


def test_a_json_channel_is_listed_but_skipped_with_a_warning(tmp_path: Path) -> None:
    sent = sample_messages(ros1=False, n=3)
    path = write_mcap(tmp_path / "a.mcap", sent, extra_json_channel=True)
    with open_bag(path) as reader:
        notes = next(c for c in reader.connections if c.topic == "/notes")
        assert not notes.readable
        assert len(list(reader.messages())) == len(sent)
        assert "topic /notes: unsupported encoding 'json', skipped" in reader.health.warnings
        assert [bytes(m.data) for m in reader.messages([notes])] == [b'{"note": 1}']


def test_a_truncated_file_reads_as_far_as_it_goes_and_is_damaged(tmp_path: Path) -> None:
    sent = sample_messages(ros1=False, n=200)
    whole = write_mcap(tmp_path / "whole.mcap", sent, compression="zstd", chunk_size=2000)
    data = whole.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    got = _read(cut)
    with open_bag(cut) as reader:
        list(reader.messages())
        assert reader.health.damaged
    expected = in_time_order(sent)
    assert 0 < len(got) < len(expected)
    assert set(got) <= set(expected)
    assert [g[2] for g in got] == sorted(g[2] for g in got)


def test_reading_one_topic_skips_chunks_without_it(tmp_path: Path) -> None:
    sent = sample_messages(ros1=False, n=60)
    path = write_mcap(tmp_path / "a.mcap", sent, chunk_size=200)
    with open_bag(path) as reader:
        count = [c for c in reader.connections if c.topic == "/count"]
        got = [m.log_time_ns for m in reader.messages(count)]
    assert got == sorted(s.log_time_ns for s in sent if s.topic == "/count")
