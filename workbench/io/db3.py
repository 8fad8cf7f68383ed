"""rosbag2 sqlite3 storage files (``.db3``), every schema from the 2018 layout to rosbag2 Jazzy.

Files are opened read-only and immutable (``?mode=ro&immutable=1``), so SQLite never creates
``-shm`` / ``-wal`` sidecar files next to the input. When a non-empty ``-wal`` file already sits
next to the database (a recording that was not closed), database and WAL are copied to a temporary
directory and opened there, so the data still in the WAL is read too.
"""

from __future__ import annotations

import shutil
import sqlite3
import tempfile
from collections.abc import Iterator, Mapping
from functools import cached_property
from pathlib import Path
from urllib.parse import quote

from workbench.core.errors import BagError
from workbench.io.names import normalize_msgtype
from workbench.io.storage import StorageFile, StorageTopic
from workbench.io.timeline import Segment
from workbench.io.types import Connection, Health, RawMessage

__all__ = ["Sqlite3Storage"]

_DEFINITION_FORMATS = {"ros2msg": "ros2msg", "ros2idl": "ros2idl"}


def _connect(path: Path) -> tuple[sqlite3.Connection, tempfile.TemporaryDirectory[str] | None]:
    wal = path.with_name(path.name + "-wal")
    if wal.is_file() and wal.stat().st_size > 0:
        tmp = tempfile.TemporaryDirectory(prefix="workbench-db3-")
        copy = Path(tmp.name) / path.name
        shutil.copyfile(path, copy)
        shutil.copyfile(wal, copy.with_name(copy.name + "-wal"))
        return sqlite3.connect(f"file:{quote(str(copy))}?mode=rw", uri=True, check_same_thread=False), tmp
    uri = f"file:{quote(str(path.resolve()))}?mode=ro&immutable=1"
    return sqlite3.connect(uri, uri=True, check_same_thread=False), None


class Sqlite3Storage(StorageFile):
    """One sqlite3 storage file. ``count=True`` counts the messages per topic at open."""

    storage = "sqlite3"

    def __init__(self, path: Path, health: Health, shown_path: Path | None = None, *,
                 count: bool = False) -> None:
        super().__init__(path, health, shown_path)
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        try:
            self._db, self._tmp = _connect(path)
            if self._tmp is not None:
                health.warn(f"{self.shown_path.name}: read together with its -wal file "
                            "(the recording was not closed cleanly)")
            self._open(count=count)
        except sqlite3.Error as err:
            self.close()
            msg = f"{self.shown_path}: cannot be read as a rosbag2 sqlite3 database: {err}"
            raise BagError(msg) from err
        except BagError:
            self.close()
            raise

    def _open(self, *, count: bool) -> None:
        db = self._db
        tables = {name for (name,) in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if not {"topics", "messages"} <= tables:
            msg = (f"{self.shown_path}: SQLite database without the rosbag2 tables 'topics' and 'messages' "
                   f"(has: {', '.join(sorted(tables)) or 'no tables'})")
            raise BagError(msg)
        columns = {row[1] for row in db.execute("PRAGMA table_info(topics)")}
        definitions: dict[str, tuple[str, str, str]] = {}
        if "message_definitions" in tables:
            for msgtype, encoding, text, digest in db.execute(
                "SELECT topic_type, encoding, encoded_message_definition, type_description_hash "
                "FROM message_definitions ORDER BY id"
            ):
                fmt = _DEFINITION_FORMATS.get(str(encoding), "")
                definitions[normalize_msgtype(str(msgtype))] = (str(text) if fmt else "", fmt, str(digest))
        counts: dict[int, int] = {}
        if count:
            counts = dict(db.execute("SELECT topic_id, COUNT(*) FROM messages GROUP BY topic_id").fetchall())
        select = ", ".join(
            column if column in columns else f"'' AS {column}"
            for column in ("serialization_format", "offered_qos_profiles", "type_description_hash")
        )
        topics = []
        for topic_id, name, msgtype, serialization, qos, type_hash in db.execute(
            f"SELECT id, name, type, {select} FROM topics ORDER BY id"
        ):
            normalized = normalize_msgtype(str(msgtype))
            text, fmt, def_hash = definitions.get(normalized, ("", "", ""))
            topics.append(StorageTopic(
                id=int(topic_id),
                topic=str(name),
                msgtype=normalized,
                # The 2018 layout has no serialization_format column; it only ever wrote CDR.
                encoding=str(serialization) if "serialization_format" in columns else "cdr",
                msgdef=text,
                msgdef_format=fmt,
                digest=str(type_hash or def_hash or ""),
                qos=str(qos or ""),
                n_messages=counts.get(int(topic_id), 0) if count else None,
            ))
        self.topics = tuple(topics)
        if "schema" in tables:
            row = db.execute("SELECT schema_version, ros_distro FROM schema").fetchone()
            if row is not None:
                self.library = f"rosbag2 sqlite3 schema {row[0]}" + (f" ({row[1]})" if row[1] else "")

    def time_range(self) -> tuple[int, int, int] | None:
        return self._time_range

    @cached_property
    def _time_range(self) -> tuple[int, int, int] | None:
        try:
            first, last, n = self._db.execute(
                "SELECT MIN(timestamp), MAX(timestamp), COUNT(*) FROM messages").fetchone()
        except sqlite3.Error as err:
            self.health.damage(f"{self.shown_path.name}: messages table cannot be read: {err}")
            return None
        if not n:
            return None
        return int(first), int(last), int(n)

    @cached_property
    def _order_clause(self) -> str:
        """ORDER BY that yields log-time order with the least work.

        With an index on timestamp (rosbag2 since Humble) the index gives the order. Without one the
        rows are usually stored in time order already, which one pass over (id, timestamp) confirms;
        only otherwise does SQLite have to sort the payloads.
        """
        db = self._db
        for _seq, index_name, *_rest in db.execute("PRAGMA index_list(messages)"):
            first_column = db.execute(f"PRAGMA index_info('{index_name}')").fetchone()
            if first_column is not None and first_column[2] == "timestamp":
                return "ORDER BY timestamp, id"
        row = db.execute(
            "SELECT EXISTS (SELECT 1 FROM (SELECT timestamp - LAG(timestamp) OVER (ORDER BY id) AS step "
            "FROM messages) WHERE step < 0)"
        ).fetchone()
        return "ORDER BY timestamp, id" if row[0] else "ORDER BY id"

    def segments(self, wanted: Mapping[int, Connection], rank: int) -> list[Segment]:
        ids = [topic.id for topic in self.topics if topic.id in wanted]
        if not ids:
            return []
        bounds = self.time_range()
        if bounds is None:
            return []
        everything = len(ids) == len(self.topics)
        conns = dict(wanted)

        def load() -> Iterator[RawMessage]:
            return self._load(conns, None if everything else ids)

        return [Segment(bounds[0], bounds[1], (rank,), load, size_bytes=self.path.stat().st_size)]

    def _load(self, conns: Mapping[int, Connection], ids: list[int] | None) -> Iterator[RawMessage]:
        where = f" WHERE topic_id IN ({', '.join('?' * len(ids))})" if ids else ""
        n = 0
        try:
            query = f"SELECT topic_id, timestamp, data FROM messages{where} {self._order_clause}"
            for topic_id, timestamp, data in self._db.execute(query, ids or ()):
                conn = conns.get(topic_id)
                if conn is not None:
                    n += 1
                    yield RawMessage(conn, timestamp, memoryview(data))
        except sqlite3.Error as err:
            self.health.damage(f"{self.shown_path.name}: reading stopped after {n} messages: {err}")

    def first_payload(self) -> bytes | None:
        try:
            row = self._db.execute("SELECT substr(data, 1, 8) FROM messages LIMIT 1").fetchone()
        except sqlite3.Error:
            return None
        return bytes(row[0]) if row is not None else None

    def close(self) -> None:
        db = getattr(self, "_db", None)
        if db is not None:
            db.close()
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None
