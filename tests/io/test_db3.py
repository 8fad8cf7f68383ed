"""Bare sqlite3 storage files: read-only, immutable, every schema."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from bagfiles import in_time_order, listing, sample_messages, write_rosbag2

from workbench.io import open_bag


def _bare(tmp_path: Path, n: int = 10) -> tuple[Path, list[tuple[str, str, int, bytes]]]:
    sent = sample_messages(ros1=False, n=n)
    bag = write_rosbag2(tmp_path / "bag", sent, "sqlite3")
    return bag / "bag.db3", in_time_order(sent)


def test_a_bare_db3_file_is_read_with_its_definitions_and_counts(tmp_path: Path) -> None:
    db3, expected = _bare(tmp_path)
    (db3.parent / "metadata.yaml").unlink()
    with open_bag(db3) as reader:
        got = [(m.connection.topic, m.connection.msgtype, m.log_time_ns, bytes(m.data))
               for m in reader.messages()]
        chatter = next(c for c in reader.connections if c.topic == "/chatter")
        assert reader.summary.format == "ros2-sqlite3"
        assert reader.summary.n_announced == len(expected)
        assert reader.summary.start_ns == expected[0][2]
        assert reader.summary.end_ns == expected[-1][2]
    assert got == expected
    assert chatter.msgdef_format == "ros2msg"
    assert "string data" in chatter.msgdef
    assert chatter.n_announced == sum(1 for e in expected if e[0] == "/chatter")


def test_a_wal_mode_database_leaves_its_directory_untouched(tmp_path: Path) -> None:
    db3, expected = _bare(tmp_path)
    with sqlite3.connect(db3) as db:
        assert db.execute("PRAGMA journal_mode=wal").fetchone()[0] == "wal"
    db.close()
    before = listing(db3.parent)
    with open_bag(db3) as reader:
        assert len(list(reader.messages())) == len(expected)
        assert listing(db3.parent) == before
    assert listing(db3.parent) == before


def test_uncommitted_data_in_a_wal_file_is_read_from_a_copy(tmp_path: Path) -> None:
    db3, expected = _bare(tmp_path, n=4)
    keeper = sqlite3.connect(db3)
    keeper.execute("PRAGMA journal_mode=wal")
    keeper.execute("PRAGMA wal_autocheckpoint=0")
    keeper.execute("INSERT INTO messages (topic_id, timestamp, data) "
                   "SELECT topic_id, timestamp + 1000000000000, data FROM messages")
    keeper.commit()
    wal = db3.with_name(db3.name + "-wal")
    assert wal.stat().st_size > 0
    before = listing(db3.parent)
    try:
        with open_bag(db3) as reader:
            assert len(list(reader.messages())) == 2 * len(expected)
            assert any("-wal" in w for w in reader.health.warnings)
        assert listing(db3.parent) == before
    finally:
        keeper.close()


def test_the_2018_schema_without_serialization_format_reads_as_cdr(tmp_path: Path) -> None:
    path = tmp_path / "old.db3"
    with sqlite3.connect(path) as db:
        db.execute("CREATE TABLE topics(id INTEGER PRIMARY KEY,name TEXT NOT NULL,type TEXT NOT NULL)")
        db.execute("CREATE TABLE messages(id INTEGER PRIMARY KEY,topic_id INTEGER NOT NULL,"
                   "timestamp INTEGER NOT NULL, data BLOB NOT NULL)")
        db.execute("INSERT INTO topics VALUES (1, '/t', 'std_msgs/String')")
        db.executemany("INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?, ?)",
                       [(30, b"\x00\x01\x00\x00c"), (10, b"\x00\x01\x00\x00a"), (20, b"\x00\x01\x00\x00b")])
    db.close()
    with open_bag(path) as reader:
        (conn,) = reader.connections
        got = [(m.log_time_ns, bytes(m.data)[-1:]) for m in reader.messages()]
    assert (conn.msgtype, conn.encoding) == ("std_msgs/msg/String", "cdr")
    assert got == [(10, b"a"), (20, b"b"), (30, b"c")]


def test_reading_a_subset_of_topics_selects_in_sql(tmp_path: Path) -> None:
    db3, expected = _bare(tmp_path)
    with open_bag(db3.parent) as reader:
        count = [c for c in reader.connections if c.topic == "/count"]
        got = [(m.connection.topic, m.log_time_ns) for m in reader.messages(count)]
    assert got == [(e[0], e[2]) for e in expected if e[0] == "/count"]


def test_a_sqlite_database_that_is_not_a_bag_is_refused(tmp_path: Path) -> None:
    import pytest

    from workbench.core.errors import BagError

    path = tmp_path / "other.db3"
    with sqlite3.connect(path) as db:
        db.execute("CREATE TABLE people(name TEXT)")
    db.close()
    with pytest.raises(BagError, match="without the rosbag2 tables"):
        open_bag(path)
