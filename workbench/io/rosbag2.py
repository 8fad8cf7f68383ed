"""rosbag2 bags: a directory with ``metadata.yaml`` and storage files, or one bare storage file.

Storage files are sqlite3 databases or MCAP files (told apart by their bytes), one or several
(split bags, merged into one log-time order). File-level zstd compression is undone into a
temporary directory that lives as long as the reader (never next to the input); message-level zstd
compression is undone payload by payload. A bare storage file whose payloads start with the zstd
magic (a per-message-compressed split part without its metadata.yaml) is decompressed as well.

Topics of ``metadata.yaml`` and of the storage files are matched by name and type only. QoS strings
differ between the two in real bags (rosbag2's own ``talker`` fixtures), so they are compared only
to warn. When metadata and storage disagree, the bag is still read and the health says how:

* a storage topic missing from metadata.yaml is read anyway (announced count unknown);
* a metadata topic with messages that no storage file has is reported;
* a serialization format that differs follows metadata.yaml, as rosbag2 itself does; a format
  other than ``cdr`` / ``ros1`` (``wrong_format`` in rosbag2's ``wrong_rmw_test``) leaves the topic
  listed but unreadable, so :meth:`BagReader.messages` skips it with a warning. A bag whose every
  topic is like that opens, yields nothing and says why in its health; it is not an error, so that
  the same rule holds for MCAP files with JSON or protobuf channels next to ROS ones.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import zstandard

from workbench.core.deps import DeferredMapping
from workbench.core.errors import BagError
from workbench.io.compression import ZSTD_MAGIC, zstd_decompress
from workbench.io.reader import BagReader
from workbench.io.sniff import MCAP_MAGIC, SQLITE_MAGIC, has_bag_magic, read_head
from workbench.io.storage import StorageFile, StorageTopic
from workbench.io.timeline import Segment
from workbench.io.types import BagFormat, BagSummary, Connection, RawMessage

if TYPE_CHECKING:
    from workbench.io.metadata import Rosbag2Metadata

__all__ = ["STORAGES", "McapReader", "Rosbag2Reader"]

STORAGES: Mapping[str, type[StorageFile]] = DeferredMapping({
    "sqlite3": "workbench.io.db3:Sqlite3Storage",
    "mcap": "workbench.io.mcapfile:McapStorage",
})
"""Storage kind -> storage file class (its module imported when a file of that kind is opened)."""

_MAGICS = ((SQLITE_MAGIC, "sqlite3"), (MCAP_MAGIC, "mcap"))
_FORMATS: dict[str, BagFormat] = {"sqlite3": "ros2-sqlite3", "mcap": "ros2-mcap"}


def _storage_kind(path: Path, shown: Path) -> str:
    head = read_head(path, 16)
    for magic, kind in _MAGICS:
        if head.startswith(magic):
            return kind
    msg = f"{shown}: not a rosbag2 storage file (neither SQLite nor MCAP)"
    raise BagError(msg)


def _qos(text: str) -> object:
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text.strip()


@dataclass(slots=True)
class _Topic:
    """A connection being assembled from metadata.yaml and the storage files."""

    topic: str
    msgtype: str
    encoding: str
    declared: bool
    n_announced: int | None
    qos: str = ""
    msgdef: str = ""
    msgdef_format: str = ""
    digest: str = ""
    stored: bool = False

    def connection(self, conn_id: int) -> Connection:
        return Connection(conn_id, self.topic, self.msgtype, self.encoding or "cdr", self.msgdef,
                          self.msgdef_format, self.digest, self.n_announced)


class Rosbag2Reader(BagReader):
    """A rosbag2 directory or bare storage file (see the module docstring)."""

    _plain_mcap = False

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self._storages: list[StorageFile] = []
        self._maps: list[dict[int, Connection]] = []
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        self._message_zstd = False
        try:
            self._open()
        except BaseException:
            self._release()
            raise

    # -- opening -----------------------------------------------------------------------------

    def _open(self) -> None:
        meta: Rosbag2Metadata | None = None
        if self.path.is_dir():
            from workbench.io.metadata import KNOWN_VERSIONS, read_metadata  # bag directories only

            meta_path = self.path / "metadata.yaml"
            if not meta_path.is_file():
                msg = f"{self.path}: directory without metadata.yaml is not a rosbag2 bag"
                raise BagError(msg)
            meta = read_metadata(meta_path)
            if meta.version not in KNOWN_VERSIONS:
                self.health.warn(f"metadata.yaml version {meta.version} is not one of the known 1 to 9; "
                                 "reading the keys it shares with them")
            files = self._listed_files(meta)
        elif self.path.is_file():
            files = [self.path]
        else:
            msg = f"{self.path}: no such file or directory"
            raise BagError(msg)
        if meta is not None and meta.compression_mode in {"file", "message"} \
                and meta.compression_format not in {"zstd", ""}:
            msg = f"{self.path}: compression format {meta.compression_format!r} is not supported (zstd)"
            raise BagError(msg)
        self._open_storages(files, count=meta is None)
        self._message_zstd = meta is not None and meta.compression_mode == "message"
        if meta is None:
            payload = self._storages[0].first_payload()
            if payload is not None and payload.startswith(ZSTD_MAGIC):
                self._message_zstd = True
                self.health.warn("payloads are zstd-compressed (rosbag2 per-message compression, "
                                 "no metadata.yaml); decompressing them")
        self._build_connections(meta)
        self._summarize(meta, files)

    def _listed_files(self, meta: Rosbag2Metadata) -> list[Path]:
        if not meta.relative_file_paths:
            found = sorted(p for p in self.path.iterdir()
                           if p.is_file() and p.name != "metadata.yaml" and has_bag_magic(read_head(p, 16)))
            if not found:
                msg = f"{self.path}: metadata.yaml lists no storage files and the directory has none"
                raise BagError(msg)
            return found
        files: list[Path] = []
        missing: list[str] = []
        for name in meta.relative_file_paths:
            candidate = self.path / name
            if not candidate.is_file() and (self.path / Path(name).name).is_file():
                candidate = self.path / Path(name).name
            if candidate.is_file():
                files.append(candidate)
            else:
                missing.append(name)
        if not files:
            msg = f"{self.path}: storage files listed in metadata.yaml are missing: {', '.join(missing)}"
            raise BagError(msg)
        if missing:
            self.health.damage(f"storage files listed in metadata.yaml are missing: {', '.join(missing)}")
        return files

    def _decompressed_copy(self, path: Path) -> Path:
        """Decompress a file-compressed storage file into the reader's temporary directory."""
        if self._tmp is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="workbench-rosbag2-")
        name = path.name.removesuffix(".zstd") if path.name.endswith(".zstd") else path.name + ".raw"
        target = Path(self._tmp.name) / name
        try:
            with path.open("rb") as source, target.open("wb") as sink:
                zstandard.ZstdDecompressor().copy_stream(source, sink)
        except zstandard.ZstdError as err:
            self.health.damage(f"{path.name}: zstd decompression failed ({err}); "
                               "reading what was decompressed")
        return target

    def _open_storages(self, files: Sequence[Path], *, count: bool) -> None:
        errors: list[BagError] = []
        for shown in files:
            actual = shown
            try:
                if read_head(shown, 4) == ZSTD_MAGIC:
                    if shown == self.path:
                        msg = (f"{shown}: zstd-compressed rosbag2 storage file; "
                               "open its bag directory (with metadata.yaml) instead")
                        raise BagError(msg)
                    actual = self._decompressed_copy(shown)
                kind = _storage_kind(actual, shown)
                self._storages.append(STORAGES[kind](actual, self.health, shown, count=count))
            except BagError as err:
                if len(files) == 1:
                    raise
                errors.append(err)
                self.health.damage(f"{shown.name}: skipped, cannot be opened ({err})")
        if not self._storages:
            raise errors[0]

    def _build_connections(self, meta: Rosbag2Metadata | None) -> None:
        if meta is None and len(self._storages) == 1:
            storage = self._storages[0]
            conns = [Connection(t.id, t.topic, t.msgtype, t.encoding or "cdr", t.msgdef, t.msgdef_format,
                                t.digest, t.n_messages) for t in storage.topics]
            self.connections = tuple(conns)
            self._maps = [{conn.id: conn for conn in conns}]
            return
        topics: list[_Topic] = []
        index: dict[tuple[str, str], int] = {}
        for declared in meta.topics if meta is not None else ():
            key = (declared.name, declared.msgtype)
            if key not in index:
                index[key] = len(topics)
                topics.append(_Topic(declared.name, declared.msgtype, declared.serialization_format, True,
                                     declared.message_count, declared.qos, digest=declared.type_hash))
        placed: list[dict[int, int]] = []
        qos_differs: list[str] = []
        for storage in self._storages:
            where: dict[int, int] = {}
            for stored in storage.topics:
                key = (stored.topic, stored.msgtype)
                if key not in index:
                    index[key] = len(topics)
                    topics.append(self._undeclared(stored, storage, meta is not None))
                entry = topics[index[key]]
                self._merge(entry, stored, qos_differs)
                where[stored.id] = index[key]
            placed.append(where)
        for entry in topics:
            if entry.declared and not entry.stored and entry.n_announced:
                self.health.warn(f"topic {entry.topic} ({entry.msgtype}): metadata.yaml announces "
                                 f"{entry.n_announced} messages but no storage file has the topic")
        if qos_differs:
            names = ", ".join(dict.fromkeys(qos_differs))
            self.health.warn(f"metadata.yaml and storage disagree on the QoS profiles of {names}; "
                             "topics matched by name and type")
        conns = [entry.connection(i + 1) for i, entry in enumerate(topics)]
        self.connections = tuple(conns)
        self._maps = [{sid: conns[i] for sid, i in where.items()} for where in placed]

    def _undeclared(self, stored: StorageTopic, storage: StorageFile, has_meta: bool) -> _Topic:
        if has_meta:
            self.health.warn(f"topic {stored.topic} ({stored.msgtype}) is in {storage.shown_path.name} "
                             "but not in metadata.yaml; read anyway")
        return _Topic(stored.topic, stored.msgtype, stored.encoding, False, None if has_meta else 0,
                      stored.qos)

    def _merge(self, entry: _Topic, stored: StorageTopic, qos_differs: list[str]) -> None:
        if not entry.declared and entry.n_announced is not None:
            entry.n_announced = None if stored.n_messages is None else entry.n_announced + stored.n_messages
        if entry.declared and stored.encoding and entry.encoding and stored.encoding != entry.encoding:
            self.health.warn(f"topic {entry.topic}: metadata.yaml says serialization {entry.encoding!r}, "
                             f"storage says {stored.encoding!r}; following metadata.yaml")
        if not entry.encoding:
            entry.encoding = stored.encoding
        if entry.declared and entry.qos and stored.qos and _qos(entry.qos) != _qos(stored.qos):
            qos_differs.append(entry.topic)
        if not entry.msgdef and stored.msgdef:
            entry.msgdef, entry.msgdef_format = stored.msgdef, stored.msgdef_format
        entry.digest = entry.digest or stored.digest
        entry.stored = True

    def _summarize(self, meta: Rosbag2Metadata | None, files: Sequence[Path]) -> None:
        kinds = {storage.storage for storage in self._storages}
        kind = kinds.pop() if len(kinds) == 1 else "mixed"
        fmt: BagFormat = "mcap" if self._plain_mcap else _FORMATS.get(kind, "ros2-sqlite3")
        if meta is not None and meta.compression_mode == "file":
            compression = "zstd-file"
        elif self._message_zstd:
            compression = "zstd-message"
        else:
            names = {storage.compression for storage in self._storages}
            compression = names.pop() if len(names) == 1 else "mixed"
        n_announced: int | None
        if meta is not None:
            start, end, n_announced = meta.start_ns, meta.end_ns, meta.message_count
        else:
            ranges = [r for r in (storage.time_range() for storage in self._storages) if r is not None]
            start = min((r[0] for r in ranges), default=None)
            end = max((r[1] for r in ranges), default=None)
            counts = [conn.n_announced for conn in self.connections]
            n_announced = sum(c for c in counts if c is not None) if None not in counts else None
        libraries = dict.fromkeys(storage.library for storage in self._storages if storage.library)
        parts = [f"rosbag2 metadata v{meta.version}"] if meta is not None else []
        library = "; ".join([*parts, *libraries])
        self.summary = BagSummary(
            path=self.path,
            format=fmt,
            storage=kind,
            compression=compression,
            files=tuple(files),
            size_bytes=sum(path.stat().st_size for path in files),
            start_ns=start,
            end_ns=end,
            n_announced=n_announced,
            library=library,
        )

    # -- reading -----------------------------------------------------------------------------

    def _splittable(self) -> bool:
        # A file-compressed bag is decompressed whole at open: each task of a split would do it again.
        return self._tmp is None and all(storage.splittable for storage in self._storages)

    def _segments(self, selected: Sequence[Connection]) -> list[Segment]:
        ids = {conn.id for conn in selected}
        segments: list[Segment] = []
        for rank, (storage, mapping) in enumerate(zip(self._storages, self._maps, strict=True)):
            wanted = {sid: conn for sid, conn in mapping.items() if conn.id in ids}
            if wanted:
                segments.extend(storage.segments(wanted, rank))
        return segments

    def _read(self, selected: Sequence[Connection],
              keys: frozenset[tuple[int, ...]] | None) -> Iterator[RawMessage]:
        messages = super()._read(selected, keys)
        return self._decompressed(messages) if self._message_zstd else messages

    def _decompressed(self, messages: Iterator[RawMessage]) -> Iterator[RawMessage]:
        for message in messages:
            try:
                data = zstd_decompress(message.data)
            except BagError as err:
                self.health.damage(f"{self.path.name}: topic {message.connection.topic}: payloads skipped "
                                   f"({err})")
                continue
            except zstandard.ZstdError:
                self.health.damage(f"topic {message.connection.topic}: payloads that are not valid zstd "
                                   "were skipped")
                continue
            yield RawMessage(message.connection, message.log_time_ns, memoryview(data))

    def _release(self) -> None:
        for storage in self._storages:
            storage.close()
        self._storages = []
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None


class McapReader(Rosbag2Reader):
    """An MCAP file not written by rosbag2, read like a bare rosbag2 MCAP storage file.

    Connection ids are the MCAP channel ids; channels whose message encoding is not ``cdr`` or
    ``ros1`` (JSON, protobuf, ...) are listed but skipped unless asked for.
    """

    _plain_mcap = True
