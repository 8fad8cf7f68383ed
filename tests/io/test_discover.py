"""find_bags expands command-line paths into bags, deterministically."""

from __future__ import annotations

from pathlib import Path

import pytest
from bagfiles import sample_messages, write_mcap, write_ros1, write_rosbag2

from workbench.core.errors import BagError
from workbench.io import find_bags


def test_folders_are_searched_recursively_and_sorted_by_path(tmp_path: Path) -> None:
    sent1, sent2 = sample_messages(ros1=True, n=2), sample_messages(ros1=False, n=2)
    (tmp_path / "b" / "deep").mkdir(parents=True)
    first = write_ros1(tmp_path / "b" / "deep" / "z.bag", sent1)
    second = write_mcap(tmp_path / "b" / "a.mcap", sent2)
    third = write_ros1(tmp_path / "c.bag", sent1)
    (tmp_path / "notes.txt").write_text("not a bag")
    assert find_bags([tmp_path]) == [second, first, third]


def test_a_rosbag2_directory_is_one_bag_and_its_storage_files_are_not_listed(tmp_path: Path) -> None:
    bag = write_rosbag2(tmp_path / "run1", sample_messages(ros1=False, n=2), "sqlite3")
    assert find_bags([tmp_path]) == [bag]
    assert find_bags([bag]) == [bag]


def test_files_with_bag_bytes_but_another_name_are_found(tmp_path: Path) -> None:
    hidden = write_ros1(tmp_path / "recording.active", sample_messages(ros1=True, n=2))
    assert find_bags([tmp_path]) == [hidden]


def test_a_broken_file_with_a_bag_suffix_is_listed_so_it_gets_a_diagnosis(tmp_path: Path) -> None:
    broken = tmp_path / "broken.bag"
    broken.write_bytes(b"garbage")
    (tmp_path / "broken.bag-wal").write_bytes(b"x")
    assert find_bags([tmp_path]) == [broken]


def test_paths_given_twice_are_listed_once(tmp_path: Path) -> None:
    bag = write_ros1(tmp_path / "a.bag", sample_messages(ros1=True, n=2))
    assert find_bags([bag, tmp_path, bag]) == [bag]


def test_a_missing_path_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="no such file"):
        find_bags([tmp_path / "missing"])
