"""Opening a bag of any format: sniff its bytes, pick the reader from one mapping."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from workbench.core.deps import DeferredMapping
from workbench.io.reader import BagReader
from workbench.io.sniff import sniff_format
from workbench.io.types import BagFormat

__all__ = ["READERS", "open_bag"]

READERS: Mapping[BagFormat, type[BagReader]] = DeferredMapping({
    "ros1": "workbench.io.ros1:Ros1Reader",
    "ros2-sqlite3": "workbench.io.rosbag2:Rosbag2Reader",
    "ros2-mcap": "workbench.io.rosbag2:Rosbag2Reader",
    "mcap": "workbench.io.rosbag2:McapReader",
})
"""Bag format -> reader class (each reader's module is imported when a bag of its format is opened:
an MCAP ingest loads neither the ROS 1 reader nor SQLite storage)."""


def open_bag(path: Path) -> BagReader:
    """Open the bag at ``path`` (a file, or a rosbag2 directory with metadata.yaml).

    The format comes from the file's bytes (:func:`sniff_format`), never from its name. Use the
    result as a context manager. Damage found while reading is reported in ``reader.health``.

    Raises:
        BagError: one line naming the file and why it cannot be opened at all.
    """
    path = Path(path)
    return READERS[sniff_format(path)](path)
