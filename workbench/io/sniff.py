"""Telling bag formats apart by their first bytes, never by the file name.

Rules:

* ``#ROSBAG V2.0`` -> ``ros1`` (other ROS 1 bag versions are refused).
* ``SQLite format 3\\0`` -> ``ros2-sqlite3``.
* ``\\x89MCAP0\\r\\n`` -> ``ros2-mcap`` when rosbag2 wrote it: the header's profile is ``ros2``, or its
  library names rosbag2, or a ``metadata.yaml`` sits next to it; otherwise ``mcap``.
* a directory with ``metadata.yaml`` -> by its ``storage_identifier`` (by the first storage file's
  bytes when the identifier is missing).
* zstd magic -> refused: a file-compressed rosbag2 storage file must be opened via its bag directory.
"""

from __future__ import annotations

import struct
from pathlib import Path

from workbench.core.errors import BagError
from workbench.io.compression import ZSTD_MAGIC
from workbench.io.types import BagFormat

__all__ = [
    "MCAP_MAGIC",
    "ROS1_MAGIC",
    "SQLITE_MAGIC",
    "ZSTD_MAGIC",
    "has_bag_magic",
    "mcap_header",
    "read_head",
    "sniff_format",
]

ROS1_MAGIC = b"#ROSBAG V2.0\n"
SQLITE_MAGIC = b"SQLite format 3\x00"
MCAP_MAGIC = b"\x89MCAP0\r\n"

_STORAGE_FORMATS: dict[str, BagFormat] = {"sqlite3": "ros2-sqlite3", "mcap": "ros2-mcap"}
_HEAD = 4096


def read_head(path: Path, size: int = _HEAD) -> bytes:
    """The first ``size`` bytes of ``path`` (BagError when it cannot be read)."""
    try:
        with path.open("rb") as file:
            return file.read(size)
    except OSError as err:
        msg = f"{path}: cannot be read: {err.strerror or err}"
        raise BagError(msg) from err


def has_bag_magic(head: bytes) -> bool:
    """Whether ``head`` starts like a bag or bag storage file (zstd-compressed storage included)."""
    return head.startswith((b"#ROSBAG V", SQLITE_MAGIC, MCAP_MAGIC, ZSTD_MAGIC))


def mcap_header(head: bytes) -> tuple[str, str]:
    """(profile, library) from the Header record that follows the magic; empty when unreadable."""
    pos = len(MCAP_MAGIC)
    try:
        opcode, _length = struct.unpack_from("<BQ", head, pos)
        if opcode != 0x01:
            return "", ""
        pos += 9
        (n,) = struct.unpack_from("<I", head, pos)
        profile = head[pos + 4 : pos + 4 + n].decode("utf-8", "replace")
        pos += 4 + n
        (n,) = struct.unpack_from("<I", head, pos)
        library = head[pos + 4 : pos + 4 + n].decode("utf-8", "replace")
    except struct.error:
        return "", ""
    return profile, library


def _mcap_format(path: Path, head: bytes) -> BagFormat:
    profile, library = mcap_header(head)
    if profile == "ros2" or "rosbag2" in library.lower() or (path.parent / "metadata.yaml").is_file():
        return "ros2-mcap"
    return "mcap"


def _file_format(path: Path) -> BagFormat:
    head = read_head(path)
    if not head:
        msg = f"{path}: empty file (0 bytes), not a bag"
        raise BagError(msg)
    if head.startswith(ROS1_MAGIC):
        return "ros1"
    if head.startswith(b"#ROSBAG V"):
        version = head[9:12].decode("ascii", "replace")
        msg = f"{path}: ROS 1 bag version {version} is not supported (only 2.0)"
        raise BagError(msg)
    if head.startswith(SQLITE_MAGIC):
        return "ros2-sqlite3"
    if head.startswith(MCAP_MAGIC):
        return _mcap_format(path, head)
    if head.startswith(ZSTD_MAGIC):
        msg = (f"{path}: zstd-compressed rosbag2 storage file; "
               "open its bag directory (with metadata.yaml) instead")
        raise BagError(msg)
    msg = f"{path}: not a bag (unknown file signature {head[:8].hex(' ')})"
    raise BagError(msg)


def _directory_format(path: Path) -> BagFormat:
    from workbench.io.metadata import read_metadata  # bag directories only

    meta_path = path / "metadata.yaml"
    if not meta_path.is_file():
        msg = f"{path}: directory without metadata.yaml is not a rosbag2 bag; open its storage files instead"
        raise BagError(msg)
    meta = read_metadata(meta_path)
    if meta.storage_identifier:
        try:
            return _STORAGE_FORMATS[meta.storage_identifier]
        except KeyError:
            msg = (f"{path}: storage {meta.storage_identifier!r} in metadata.yaml is not supported "
                   f"({', '.join(_STORAGE_FORMATS)})")
            raise BagError(msg) from None
    for name in meta.relative_file_paths:
        storage = path / name
        if storage.is_file():
            head = read_head(storage, 16)
            if head.startswith(SQLITE_MAGIC):
                return "ros2-sqlite3"
            if head.startswith(MCAP_MAGIC):
                return "ros2-mcap"
    msg = f"{path}: metadata.yaml names no storage_identifier and no readable storage file"
    raise BagError(msg)


def sniff_format(path: Path) -> BagFormat:
    """The format of the bag at ``path`` (a file or a rosbag2 directory), from its bytes.

    Raises:
        BagError: one line naming the file and why it is not a bag (missing, empty, unknown
            signature, zstd-compressed storage file, unsupported version or storage).
    """
    if path.is_dir():
        return _directory_format(path)
    if not path.exists():
        msg = f"{path}: no such file or directory"
        raise BagError(msg)
    return _file_format(path)
