"""What every reader promises: selection, counting, closing, one-line errors."""

from __future__ import annotations

from pathlib import Path

import pytest
from bagfiles import sample_messages, write_mcap, write_ros1

from workbench.core.errors import BagError
from workbench.io import READERS, Connection, open_bag


def test_open_bag_picks_the_reader_from_the_format_mapping(tmp_path: Path) -> None:
    bag = write_ros1(tmp_path / "a.bag", sample_messages(ros1=True, n=2))
    with open_bag(bag) as reader:
        assert type(reader) is READERS["ros1"]
        assert reader.summary.format == "ros1"


def test_n_read_counts_the_messages_yielded(tmp_path: Path) -> None:
    sent = sample_messages(ros1=True, n=9)
    with open_bag(write_ros1(tmp_path / "a.bag", sent)) as reader:
        it = reader.messages()
        next(it)
        next(it)
        assert reader.health.n_read == 2
        list(it)
        assert reader.health.n_read == len(sent)


def test_a_connection_from_another_bag_is_refused(tmp_path: Path) -> None:
    with open_bag(write_ros1(tmp_path / "a.bag", sample_messages(ros1=True, n=2))) as reader:
        stranger = Connection(99, "/elsewhere", "std_msgs/msg/String", "ros1")
        with pytest.raises(BagError, match="does not belong"):
            reader.messages([stranger])


def test_an_empty_selection_yields_nothing(tmp_path: Path) -> None:
    with open_bag(write_mcap(tmp_path / "a.mcap", sample_messages(ros1=False, n=2))) as reader:
        assert list(reader.messages([])) == []


def test_a_closed_reader_refuses_to_read(tmp_path: Path) -> None:
    reader = open_bag(write_ros1(tmp_path / "a.bag", sample_messages(ros1=True, n=2)))
    with reader:
        pass
    with pytest.raises(BagError, match="closed"):
        reader.messages()
    reader.close()


def test_summary_gives_times_files_and_size(tmp_path: Path) -> None:
    sent = sample_messages(ros1=True, n=5)
    bag = write_ros1(tmp_path / "a.bag", sent)
    with open_bag(bag) as reader:
        summary = reader.summary
    times = sorted(s.log_time_ns for s in sent)
    assert (summary.start_ns, summary.end_ns) == (times[0], times[-1])
    assert summary.files == (bag,)
    assert summary.size_bytes == bag.stat().st_size
    assert summary.storage == "rosbag1"
