"""Formats are told apart by their bytes, never by their names."""

from __future__ import annotations

from pathlib import Path

import pytest
from bagfiles import sample_messages, write_mcap, write_ros1, write_rosbag2

from workbench.core.errors import BagError
from workbench.io import sniff_format


def test_a_ros1_bag_is_recognised_whatever_its_name(tmp_path: Path) -> None:
    bag = write_ros1(tmp_path / "data.mcap", sample_messages(ros1=True, n=3))
    assert sniff_format(bag) == "ros1"


def test_a_sqlite_file_named_bag_is_rosbag2_sqlite3(tmp_path: Path) -> None:
    write_rosbag2(tmp_path / "b", sample_messages(ros1=False, n=3), "sqlite3")
    renamed = tmp_path / "looks_like_ros1.bag"
    (tmp_path / "b" / "b.db3").rename(renamed)
    assert sniff_format(renamed) == "ros2-sqlite3"


def test_a_rosbag2_directory_is_sniffed_from_its_storage_identifier(tmp_path: Path) -> None:
    sent = sample_messages(ros1=False, n=3)
    assert sniff_format(write_rosbag2(tmp_path / "s", sent, "sqlite3")) == "ros2-sqlite3"
    assert sniff_format(write_rosbag2(tmp_path / "m", sent, "mcap")) == "ros2-mcap"


def test_mcap_with_ros2_profile_is_rosbag2_and_without_it_plain(tmp_path: Path) -> None:
    sent = sample_messages(ros1=False, n=3)
    assert sniff_format(write_mcap(tmp_path / "a.mcap", sent, profile="ros2")) == "ros2-mcap"
    assert sniff_format(write_mcap(tmp_path / "b.mcap", sent, profile="")) == "mcap"


def test_mcap_next_to_a_metadata_yaml_counts_as_rosbag2_storage(tmp_path: Path) -> None:
    (tmp_path / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    assert sniff_format(write_mcap(tmp_path / "b.mcap", sample_messages(ros1=False, n=3))) == "ros2-mcap"


def test_a_standalone_zstd_storage_file_is_refused_with_a_hint(tmp_path: Path) -> None:
    path = tmp_path / "x.db3.zstd"
    path.write_bytes(b"\x28\xb5\x2f\xfd" + b"\0" * 16)
    with pytest.raises(BagError, match=r"zstd-compressed rosbag2 storage file; open its bag directory"):
        sniff_format(path)


@pytest.mark.parametrize(
    ("content", "reason"),
    [(b"", "empty file"), (b"PK\x03\x04 zip archive", "unknown file signature"),
     (b"#ROSBAG V1.2\n", "version 1.2 is not supported")],
)
def test_files_that_are_not_bags_get_a_one_line_reason_naming_them(tmp_path: Path, content: bytes,
                                                                   reason: str) -> None:
    path = tmp_path / "thing.bag"
    path.write_bytes(content)
    with pytest.raises(BagError, match=reason) as info:
        sniff_format(path)
    assert str(path) in str(info.value)
    assert "\n" not in str(info.value)


def test_a_missing_path_and_a_plain_directory_are_refused(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="no such file"):
        sniff_format(tmp_path / "nope.bag")
    with pytest.raises(BagError, match=r"without metadata\.yaml"):
        sniff_format(tmp_path)
