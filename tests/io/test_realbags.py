"""Every file of ../shared/realbags/INDEX.md gives the outcome the index predicts, or better.

``OUTCOMES`` is the table this reader promises, one row per INDEX row:

* ``("read", n)``: opens healthy and yields ``n`` messages, which is what the bag announces;
* ``("skipped", n)``: opens, every topic has an unsupported encoding, so ``messages()`` yields none
  with a warning per topic, while naming the connections explicitly yields all ``n`` raw payloads;
* ``("damaged", n)``: opens, yields ``n`` messages and reports damage;
* ``("error", text)``: BagError, one line, naming the file, containing ``text``.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
from bagfiles import REALBAGS, listing

from workbench.core.errors import BagError
from workbench.io import find_bags, open_bag, sniff_format

pytestmark = pytest.mark.realbags

RB2 = "ros2-rosbag2-fixtures"
TESTS = f"{RB2}/rosbag2_tests/resources"
REINDEX = f"{TESTS}/reindex_test_bags"
PY_REINDEX = f"{RB2}/rosbag2_py/test/resources/mcap/reindex_test_bags/multiple_files"
ZSTD_ERROR = ("error", "zstd-compressed rosbag2 storage file; open its bag directory")

OUTCOMES: dict[str, tuple[str, int | str]] = {
    "mcap-testdata-chatter-db3/chatter.db3": ("read", 7),
    "ros1-cdcpd-rope/rope_example_11_points_2020-02-26-10-26-45.bag": ("read", 3),
    "ros1-cdcpd-rope/rope_example_2020-02-20-16-58-46.bag": ("read", 7),
    "ros1-pnpush-netft/ft_test.bag": ("read", 6636),
    "ros1-ros_numpy/test.bag": ("read", 9),
    "ros1-rosbagjs-fixtures/empty-file.bag": ("error", "empty file"),
    "ros1-rosbagjs-fixtures/example-bz2.bag": ("read", 8647),
    "ros1-rosbagjs-fixtures/example-lz4.bag": ("read", 8647),
    "ros1-rosbagjs-fixtures/example-unsorted-chunks.bag": ("read", 3),
    "ros1-rosbagjs-fixtures/example.bag": ("read", 8647),
    "ros1-rosbagjs-fixtures/no-messages.bag": ("read", 0),
    # rosbags fails on the empty definition while deserialising; raw reading is unaffected.
    "ros1-webviz-fixtures/bag-with-empty-message-definition.bag": ("read", 14),
    "ros1-webviz-fixtures/invalid.bag": ("damaged", 0),
    "ros2-evo-nav2-mcap/nav2_turtlebot.mcap": ("read", 8197),
    f"{RB2}/ros2bag/test/resources/empty_bag": ("read", 0),
    f"{RB2}/rosbag2_cpp/test/rosbag2_cpp/bags/only_services.mcap": ("read", 12),
    f"{RB2}/rosbag2_cpp/test/rosbag2_cpp/bags/only_topics.mcap": ("read", 7),
    f"{RB2}/rosbag2_cpp/test/rosbag2_cpp/bags/topics_and_services.db3": ("read", 13),
    f"{RB2}/rosbag2_cpp/test/rosbag2_cpp/bags/topics_and_services.mcap": ("read", 13),
    f"{PY_REINDEX}/multiple_files_0.mcap": ("read", 1324),
    f"{PY_REINDEX}/multiple_files_1.mcap": ("read", 1324),
    f"{PY_REINDEX}/multiple_files_2.mcap": ("read", 529),
    f"{RB2}/rosbag2_py/test/resources/mcap/talker": ("read", 20),
    f"{RB2}/rosbag2_py/test/resources/sqlite3/talker": ("read", 20),
    f"{TESTS}/compressed_bag": ("read", 0),
    f"{TESTS}/mcap/bag_with_topics_and_service_events": ("read", 10),
    f"{TESTS}/mcap/cdr_test": ("read", 7),
    f"{TESTS}/mcap/wrong_rmw_test": ("skipped", 7),
    f"{REINDEX}/file_compression/file_compression_0.db3.zstd": ZSTD_ERROR,
    f"{REINDEX}/file_compression/file_compression_1.db3.zstd": ZSTD_ERROR,
    f"{REINDEX}/file_compression/file_compression_2.db3.zstd": ZSTD_ERROR,
    f"{REINDEX}/file_compression/file_compression_3.db3.zstd": ZSTD_ERROR,
    f"{REINDEX}/message_compression/message_compression_0.db3": ("read", 380),
    f"{REINDEX}/message_compression/message_compression_1.db3": ("read", 360),
    f"{REINDEX}/message_compression/message_compression_2.db3": ("read", 360),
    f"{REINDEX}/message_compression/message_compression_3.db3": ("read", 27),
    f"{REINDEX}/multiple_files/multiple_files_0.db3": ("read", 20),
    f"{REINDEX}/multiple_files/multiple_files_1.db3": ("read", 20),
    f"{REINDEX}/multiple_files/multiple_files_2.db3": ("read", 12),
    f"{REINDEX}/multiple_files/multiple_files_3.db3": ("read", 34),
    f"{TESTS}/sqlite3/bag_with_topics_and_service_events": ("read", 10),
    f"{TESTS}/sqlite3/cdr_test": ("read", 7),
    f"{TESTS}/sqlite3/wrong_rmw_test": ("skipped", 7),
    # The 2018 pre-release layout (metadata v1, no topic_metadata) and its SQLite file named .bag.
    f"{TESTS}/test": ("read", 7),
    f"{TESTS}/test.bag": ("read", 7),
    f"{RB2}/rosbag2_transport/test/resources/mcap/test_bag_for_seek": ("read", 5),
    "ros2-truck-icp-mcap/outlier.mcap": ("read", 3),
    "synthetic-rosbags-rs/test_bag_mcap": ("read", 188),
    "synthetic-rosbags-rs/test_bag_sqlite3": ("read", 188),
}


def _index_rows(realbags: Path) -> dict[str, str]:
    rows = {}
    for line in (realbags / "INDEX.md").read_text(encoding="utf-8").splitlines():
        match = re.match(r"\| `([^`]+)` \|", line)
        if match:
            rows[match.group(1)] = line.split("|")[7]
    return rows


def test_the_outcome_table_covers_every_file_of_the_index(realbags: Path) -> None:
    assert set(_index_rows(realbags)) == set(OUTCOMES)


def test_counts_match_what_the_index_says_the_bag_announces(realbags: Path) -> None:
    for name, readers in _index_rows(realbags).items():
        match = re.search(r"read (\d+)/(\d+)", readers)
        if match:
            kind, expected = OUTCOMES[name]
            assert (kind, expected) in {("read", int(match.group(2))), ("skipped", int(match.group(2)))}, name


@pytest.mark.parametrize("name", sorted(OUTCOMES))
def test_each_indexed_file_gives_the_predicted_outcome_or_better(realbags: Path, name: str) -> None:
    path = realbags / name
    kind, expected = OUTCOMES[name]
    if kind == "error":
        with pytest.raises(BagError) as info:
            open_bag(path)
        text = str(info.value)
        assert str(expected) in text
        assert str(path) in text
        assert "\n" not in text
        return
    with open_bag(path) as reader:
        messages = list(reader.messages())
        times = [m.log_time_ns for m in messages]
        assert times == sorted(times)
        assert reader.health.n_read == len(messages)
        if kind == "read":
            assert len(messages) == expected
            assert not reader.health.damaged
            if reader.summary.n_announced is not None:
                assert reader.summary.n_announced == len(messages)
        elif kind == "damaged":
            assert len(messages) == expected
            assert reader.health.damaged
        else:
            assert messages == []
            assert any("unsupported encoding 'wrong_format', skipped" in w for w in reader.health.warnings)
            assert len(list(reader.messages(reader.connections))) == expected


# -- reader findings of the index, one test each ----------------------------------------------------

WAL_MODE = [
    f"{RB2}/ros2bag/test/resources/empty_bag",
    f"{RB2}/rosbag2_py/test/resources/sqlite3/talker",
    f"{TESTS}/sqlite3/wrong_rmw_test",
    f"{TESTS}/test",
    f"{REINDEX}/message_compression/message_compression_0.db3",
    f"{REINDEX}/multiple_files/multiple_files_3.db3",
]


@pytest.mark.parametrize("name", WAL_MODE)
def test_wal_mode_db3_files_get_no_sidecar_files(realbags: Path, tmp_path: Path, name: str) -> None:
    source = realbags / name
    copy = tmp_path / source.name
    if source.is_dir():
        shutil.copytree(source, copy)
        db3 = next(copy.glob("*.db3"))
    else:
        shutil.copy(source, copy)
        db3 = copy
    assert db3.read_bytes()[18:20] == b"\x02\x02"  # WAL mode, per the SQLite header
    before = listing(copy.parent if copy.is_file() else copy)
    with open_bag(copy) as reader:
        list(reader.messages(reader.connections))
    assert listing(copy.parent if copy.is_file() else copy) == before


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_talker_metadata_with_other_qos_strings_still_gives_all_20_messages(realbags: Path,
                                                                             storage: str) -> None:
    with open_bag(realbags / f"{RB2}/rosbag2_py/test/resources/{storage}/talker") as reader:
        topics = [m.connection.topic for m in reader.messages()]
        assert any("disagree on the QoS profiles" in w for w in reader.health.warnings)
    assert topics.count("/topic") == 10
    assert topics.count("/rosout") == 10


@pytest.mark.parametrize("name", [f"{TESTS}/mcap/bag_with_topics_and_service_events",
                                  f"{RB2}/rosbag2_cpp/test/rosbag2_cpp/bags/topics_and_services.mcap",
                                  f"{RB2}/rosbag2_cpp/test/rosbag2_cpp/bags/only_services.mcap"])
def test_service_event_topics_are_read_raw_with_their_definition_passed_through(realbags: Path,
                                                                                 name: str) -> None:
    with open_bag(realbags / name) as reader:
        events = [c for c in reader.connections if c.topic.endswith("/_service_event")]
        assert events
        assert all(c.readable and "---" in c.msgdef for c in events)
        n_events = sum(1 for m in reader.messages() if m.connection in events)
    assert n_events == sum(c.n_announced or 0 for c in events) > 0


def test_mcap_with_a_chunk_index_but_no_channels_in_its_summary_is_read(realbags: Path) -> None:
    path = realbags / "mcap-conformance/OneMessage/OneMessage-ch-chx-mx-rch.mcap"
    with open_bag(path) as reader:
        assert len(list(reader.messages(reader.connections))) == 1
        assert not reader.health.damaged


def test_a_bag_suffix_does_not_make_sqlite_ros1(realbags: Path) -> None:
    path = realbags / f"{TESTS}/test.bag"
    assert sniff_format(path) == "ros2-sqlite3"


def test_per_message_compressed_storage_files_give_cdr_payloads(realbags: Path) -> None:
    name = f"{REINDEX}/message_compression/message_compression_3.db3"
    with open_bag(realbags / name) as reader:
        assert reader.summary.compression == "zstd-message"
        assert all(bytes(m.data[:2]) == b"\x00\x01" for m in reader.messages())


def test_reindex_target_metadata_without_its_storage_files_is_an_error(realbags: Path) -> None:
    folder = realbags / f"{REINDEX}/target_metadata/multiple_files"
    with pytest.raises(BagError, match="missing"):
        open_bag(folder)


def test_find_bags_lists_the_realbags_folder_deterministically(realbags: Path) -> None:
    found = find_bags([realbags])
    assert found == find_bags([realbags])
    relative = {p.relative_to(realbags).as_posix() for p in found}
    assert set(OUTCOMES) <= relative
    assert not any(p.endswith(("talker/talker.db3", "empty_bag/empty_bag_0.db3")) for p in relative)


# -- the 171 MCAP conformance inputs --------------------------------------------------------------

_CONFORMANCE_DIR = REALBAGS / "mcap-conformance"
CONFORMANCE = (sorted(p.relative_to(REALBAGS).as_posix() for p in _CONFORMANCE_DIR.rglob("*.mcap"))
               if _CONFORMANCE_DIR.is_dir() else ["mcap-conformance/(absent)"])


def test_all_171_conformance_inputs_are_present(realbags: Path) -> None:
    assert len(CONFORMANCE) == 171


@pytest.mark.parametrize("name", CONFORMANCE)
def test_conformance_input_gives_exactly_the_messages_its_json_lists(realbags: Path, name: str) -> None:
    path = realbags / name
    records = json.loads(path.with_suffix(".json").read_text())["records"]
    expected = sorted(
        (int(fields["log_time"]), bytes(int(b) for b in fields["data"]))
        for fields in (dict(r["fields"]) for r in records if r["type"] == "Message")
    )
    with open_bag(path) as reader:
        got = [(m.log_time_ns, bytes(m.data)) for m in reader.messages(reader.connections)]
        assert not reader.health.damaged
    assert [t for t, _ in got] == sorted(t for t, _ in got)
    assert sorted(got) == expected


def test_an_empty_message_definition_is_passed_through_for_decode_to_judge(realbags: Path) -> None:
    with open_bag(realbags / "ros1-webviz-fixtures/bag-with-empty-message-definition.bag") as reader:
        empty = [c for c in reader.connections if not c.msgdef]
        assert empty
        assert all(c.msgtype == "led_array_msgs/msg/Status" and c.digest for c in empty)
        n_read = sum(1 for m in reader.messages() if m.connection in empty)
    assert n_read == sum(c.n_announced or 0 for c in empty) == 14
