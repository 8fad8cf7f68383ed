"""Shared fixtures for the decode tests: connections and raw messages built without the io layer."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from rosbags.interfaces import MessageDefinitionFormat
from rosbags.rosbag1 import Reader as Ros1Reader
from rosbags.rosbag2 import Reader as Ros2Reader
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from workbench.io.types import Connection, RawMessage

REALBAGS = Path(__file__).resolve().parents[2] / ".." / "shared" / "realbags"


def _realbag(relative: str) -> Path:
    """A file or bag directory under ``<repo>/../shared/realbags`` (skips the test when absent)."""
    if not REALBAGS.is_dir():
        pytest.skip(f"../shared/realbags not present: {REALBAGS}")
    path = REALBAGS / relative
    if not path.exists():
        pytest.skip(f"../shared/realbags not present: {relative} missing")
    return path


def _connection(conn: object, ros1: bool) -> Connection:
    msgdef = conn.msgdef  # type: ignore[attr-defined]
    if msgdef.format == MessageDefinitionFormat.IDL:
        fmt = "ros2idl"
    elif msgdef.format == MessageDefinitionFormat.MSG and msgdef.data:
        fmt = "ros1msg" if ros1 else "ros2msg"
    else:
        fmt = ""
    return Connection(
        id=conn.id,  # type: ignore[attr-defined]
        topic=conn.topic,  # type: ignore[attr-defined]
        msgtype=conn.msgtype,  # type: ignore[attr-defined]
        encoding="ros1" if ros1 else "cdr",
        msgdef=msgdef.data or "",
        msgdef_format=fmt,
        digest=conn.digest or "",  # type: ignore[attr-defined]
        n_announced=conn.msgcount,  # type: ignore[attr-defined]
    )


def _read_raw(path: Path, msgtype: str | None = None) -> tuple[list[Connection], Iterator[RawMessage]]:
    """All connections of a real bag, and its raw messages (optionally of one type) as memoryviews.

    Uses rosbags' readers directly, so these tests do not depend on the io layer.
    """
    ros1 = path.is_file() and path.suffix == ".bag"
    reader = Ros1Reader(path) if ros1 else Ros2Reader(path)
    reader.open()
    conns = {c.id: _connection(c, ros1) for c in reader.connections}

    def messages() -> Iterator[RawMessage]:
        try:
            wanted = [c for c in reader.connections if msgtype is None or c.msgtype == msgtype]
            for c, t, raw in reader.messages(connections=wanted):
                yield RawMessage(conns[c.id], t, memoryview(raw))
        finally:
            reader.close()

    return list(conns.values()), messages()


RealBag = Callable[[str], Path]
ReadRaw = Callable[..., tuple[list[Connection], Iterator[RawMessage]]]


@pytest.fixture(scope="session")
def realbag() -> RealBag:
    """``realbag("ros1-x/y.bag")`` -> its path, or skip the test when ../shared/realbags is absent."""
    return _realbag


@pytest.fixture(scope="session")
def read_raw() -> ReadRaw:
    """``read_raw(path, msgtype=None)`` -> (connections, raw messages) via rosbags' readers."""
    return _read_raw


@pytest.fixture(scope="session")
def humble() -> Typestore:
    return get_typestore(Stores.ROS2_HUMBLE)


@pytest.fixture(scope="session")
def noetic() -> Typestore:
    return get_typestore(Stores.ROS1_NOETIC)
