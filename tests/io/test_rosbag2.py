"""rosbag2 directories: both storages, file and message compression, split files, metadata quirks."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from bagfiles import in_time_order, join_rosbag2, listing, sample_messages, write_rosbag2

from workbench.core.errors import BagError
from workbench.io import open_bag


def _read(path: Path) -> list[tuple[str, str, int, bytes]]:
    with open_bag(path) as bag:
        return [(m.connection.topic, m.connection.msgtype, m.log_time_ns, bytes(m.data))
                for m in bag.messages()]


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
@pytest.mark.parametrize(("compression", "reported"), [("none", None), ("file", "zstd-file"),
                                                        ("message", "zstd-message")])
def test_messages_come_back_identical_and_in_time_order(tmp_path: Path, storage: str, compression: str,
                                                        reported: str | None) -> None:
    sent = sample_messages(ros1=False)
    bag = write_rosbag2(tmp_path / "bag", sent, storage, compression)
    assert _read(bag) == in_time_order(sent)
    with open_bag(bag) as reader:
        assert reader.summary.storage == storage
        assert reader.summary.n_announced == len(sent)
        if reported:
            assert reader.summary.compression == reported
        assert not reader.health.damaged


def test_file_compression_is_undone_in_a_temporary_directory_removed_on_close(tmp_path: Path) -> None:
    bag = write_rosbag2(tmp_path / "bag", sample_messages(ros1=False, n=3), "sqlite3", "file")
    before = listing(bag)
    reader = open_bag(bag)
    tmp = reader._tmp  # the temporary copy is what this test is about
    assert tmp is not None
    assert not Path(tmp.name).is_relative_to(bag)
    assert list(reader.messages())
    reader.close()
    assert not Path(tmp.name).exists()
    assert listing(bag) == before


def _split(tmp_path: Path, storage: str, overlap: bool) -> tuple[Path, list[tuple[str, str, int, bytes]]]:
    """Two storage files under one metadata.yaml."""
    first = sample_messages(ros1=False, n=20)
    second = sample_messages(ros1=False, n=20, start_ns=first[5].log_time_ns if overlap else 2 * 10**18)
    return join_rosbag2(tmp_path / "split", [first, second], storage), in_time_order(first + second)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
@pytest.mark.parametrize("overlap", [False, True])
def test_split_files_are_merged_into_one_time_order(tmp_path: Path, storage: str, overlap: bool) -> None:
    bag, expected = _split(tmp_path, storage, overlap)
    got = _read(bag)
    assert [g[2] for g in got] == [e[2] for e in expected]
    assert sorted(got) == sorted(expected)
    with open_bag(bag) as reader:
        assert len(reader.summary.files) == 2
        assert {c.topic for c in reader.connections} == {"/chatter", "/count"}
        assert len(reader.connections) == 2


def test_a_storage_topic_missing_from_metadata_is_read_with_a_warning(tmp_path: Path) -> None:
    sent = sample_messages(ros1=False, n=6)
    bag = write_rosbag2(tmp_path / "bag", sent, "sqlite3")
    meta_path = bag / "metadata.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    topics = meta["rosbag2_bagfile_information"]["topics_with_message_count"]
    meta["rosbag2_bagfile_information"]["topics_with_message_count"] = [
        t for t in topics if t["topic_metadata"]["name"] != "/count"]
    meta_path.write_text(yaml.safe_dump(meta))
    with open_bag(bag) as reader:
        got = list(reader.messages())
        count = next(c for c in reader.connections if c.topic == "/count")
        assert count.n_announced is None
        assert any("/count" in w and "not in metadata.yaml" in w for w in reader.health.warnings)
    assert len(got) == len(sent)


def test_a_missing_storage_file_is_an_error_naming_it(tmp_path: Path) -> None:
    bag = write_rosbag2(tmp_path / "bag", sample_messages(ros1=False, n=2), "sqlite3")
    (bag / "bag.db3").unlink()
    with pytest.raises(BagError, match=r"bag\.db3") as info:
        open_bag(bag)
    assert "\n" not in str(info.value)


def test_a_bad_metadata_yaml_is_an_error(tmp_path: Path) -> None:
    bag = write_rosbag2(tmp_path / "bag", sample_messages(ros1=False, n=2), "sqlite3")
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    with pytest.raises(BagError, match=r"metadata\.yaml"):
        open_bag(bag)
