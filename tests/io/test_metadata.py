"""metadata.yaml of every version parses into the same record."""

from __future__ import annotations

from pathlib import Path

import pytest

from workbench.core.errors import BagError
from workbench.io.metadata import read_metadata

V1 = """rosbag2_bagfile_information:
  version: 1
  storage_identifier: sqlite3
  relative_file_paths: [test.db3]
  duration: {nanoseconds: 10}
  starting_time: {nanoseconds_since_epoch: 100}
  message_count: 3
  topics_with_message_count:
    - topic_and_type: {name: /t, type: test_msgs/Primitives, serialization_format: cdr}
      message_count: 3
"""

V9 = """rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration: {nanoseconds: 0}
  starting_time: {nanoseconds_since_epoch: 9223372036854775807}
  message_count: 0
  topics_with_message_count:
    - topic_metadata:
        name: /t
        type: std_msgs/msg/String
        serialization_format: cdr
        offered_qos_profiles:
          - {history: keep_last, depth: 10}
        type_description_hash: RIHS01_abc
      message_count: 0
  compression_format: zstd
  compression_mode: FILE
  files:
    - {path: b_0.mcap.zstd, message_count: 0}
"""


def test_the_2018_layout_with_topic_and_type_is_read(tmp_path: Path) -> None:
    path = tmp_path / "metadata.yaml"
    path.write_text(V1)
    meta = read_metadata(path)
    assert meta.version == 1
    assert meta.relative_file_paths == ("test.db3",)
    assert (meta.start_ns, meta.end_ns, meta.message_count) == (100, 110, 3)
    (topic,) = meta.topics
    assert (topic.name, topic.msgtype, topic.message_count) == ("/t", "test_msgs/msg/Primitives", 3)


def test_version_9_qos_lists_files_and_an_empty_bag(tmp_path: Path) -> None:
    path = tmp_path / "metadata.yaml"
    path.write_text(V9)
    meta = read_metadata(path)
    assert meta.relative_file_paths == ("b_0.mcap.zstd",)
    assert (meta.start_ns, meta.end_ns) == (None, None)
    assert meta.compression_mode == "file"
    assert "keep_last" in meta.topics[0].qos
    assert meta.topics[0].type_hash == "RIHS01_abc"


def test_yaml_that_is_not_rosbag2_metadata_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "metadata.yaml"
    path.write_text("something_else: 1\n")
    with pytest.raises(BagError, match="not rosbag2 metadata"):
        read_metadata(path)
