"""Per-bag message types: a rosbags typestore built from the bag's embedded definitions.

Each connection's definition is parsed and registered on its own, so one unparsable or conflicting
definition makes only that connection undecodable (``MessageTypes.undecodable`` says why); the rest
of the bag still decodes. Types a bag carries no definition for come from a default store
(ROS 2 Humble for ``cdr`` payloads, ROS 1 Noetic for ``ros1``). Embedded definitions win over the
defaults: the bag knows what its writer used.

A bag whose definitions are complete (every type they name is defined in them, as MCAP and recent
rosbag2 bags carry them) gets a store built from its own definitions only: the default stores define
some 300 message classes on import (a quarter of a second), and such a bag needs none of them. The
default store is loaded the first time a connection needs a type its bag does not define.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rosbags.interfaces import Nodetype
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from workbench.core.errors import DecodeError
from workbench.io.types import Connection, RawMessage

__all__ = ["DEFAULT_STORES", "MessageTypes", "normalize_msgtype"]

DEFAULT_STORES: Mapping[str, Stores] = {"cdr": Stores.ROS2_HUMBLE, "ros1": Stores.ROS1_NOETIC}
"""Store used for types a bag carries no definition for, per payload encoding."""

_SEPARATOR = "=" * 80 + "\n"
_SERVICE_SPLIT = re.compile(r"^\s*---\s*$", re.MULTILINE)
_PARSE_ERRORS = (TypesysError, ValueError, KeyError, IndexError, AssertionError, SyntaxError)

Layout = tuple[Any, ...]
"""A message type flattened to nested tuples of field names and base types (see ``layout_of``)."""


def normalize_msgtype(msgtype: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` -> ``pkg/msg/Type`` (the form connections carry)."""
    parts = msgtype.strip("/").split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return "/".join(parts)


@dataclass(frozen=True, slots=True)
class _Entry:
    store: Typestore
    msgtype: str
    deserialize: Callable[[memoryview | bytes, str], object]


class MessageTypes:
    """Message types of one bag, built from its connections.

    ``undecodable`` maps a connection id to the reason its messages cannot be deserialised
    (``"service-event schema with '---'"``, ``"empty message definition ..."``, ``"type not found
    ..."``, a parse error). Connections may be added later with :meth:`add`; :meth:`deserialize`
    adds the connection of a message it has not seen.
    """

    def __init__(self, connections: Iterable[Connection] = ()) -> None:
        self.undecodable: dict[int, str] = {}
        self._entries: dict[int, _Entry] = {}
        self._connections: dict[int, Connection] = {}
        self._shared: dict[str, Typestore] = {}
        self._light: set[str] = set()  # encodings whose shared store holds the bag's definitions only
        self._layouts: dict[tuple[int, str], bool] = {}
        self._build(list(connections))

    # -- building -------------------------------------------------------------------------------

    def _build(self, connections: list[Connection]) -> None:
        """Register all definitions of a batch into one store per encoding before any use.

        Definitions that disagree with an earlier connection's get a store of their own.
        """
        parsed: dict[int, dict[str, Any]] = {}
        new: list[Connection] = []
        for conn in connections:
            if conn.id in self._connections:
                continue
            self._connections[conn.id] = conn
            new.append(conn)
            if (reason := _check_encoding(conn)) is not None:
                self.undecodable[conn.id] = reason
                continue
            try:
                typs = _parse_definition(conn)
            except DecodeError as err:
                self.undecodable[conn.id] = str(err)
                continue
            if typs:
                parsed[conn.id] = typs

        for encoding in DEFAULT_STORES:
            merged: dict[str, Any] = {}
            private: list[int] = []
            members: list[int] = []
            for conn in connections:
                own = parsed.get(conn.id)
                if own is None or conn.encoding != encoding:
                    continue
                if _conflicts(merged, own):
                    private.append(conn.id)
                else:
                    merged.update(own)
                    members.append(conn.id)
            needed = [c.msgtype for c in new if c.encoding == encoding and c.id not in private
                      and c.id not in self.undecodable]
            if encoding not in self._shared and any(c.encoding == encoding for c in connections):
                light = _complete(merged, needed)
                self._shared[encoding] = _fresh_store(encoding, merged, light=light)
                if light:
                    self._light.add(encoding)
            if encoding not in self._shared:
                continue
            if needed and encoding in self._light:
                own = _own_fielddefs(self._shared[encoding])
                if not _complete({**own, **merged}, needed):
                    # A late connection needs a type the bag does not define: the default store after all.
                    self._light.discard(encoding)
                    upgraded = self._shared[encoding] = _fresh_store(encoding, own, light=False)
                    upgraded.register({k: v for k, v in own.items() if k not in upgraded.fielddefs})
            shared = self._shared[encoding]
            batch = {k: v for k, v in merged.items() if k not in shared.fielddefs}
            registered = not _conflicts(shared.fielddefs, merged)
            if registered and batch:
                try:  # one code generation for the whole bag; per connection only when it fails
                    shared.register(batch)
                except TypesysError:
                    registered = False
            for cid in members:
                self._register(self._connections[cid], shared, {} if registered else parsed[cid])
            for cid in private:
                own = parsed[cid]
                store = _fresh_store(encoding, own, light=_complete(own, [self._connections[cid].msgtype]))
                self._register(self._connections[cid], store, own)

        for conn in connections:
            if conn.id not in self._entries and conn.id not in self.undecodable:
                self._register(conn, self._shared[conn.encoding], {})

    def _register(self, conn: Connection, store: Typestore, typs: dict[str, Any]) -> None:
        msgtype = conn.msgtype
        if typs:
            try:
                store.register(typs)
            except TypesysError as err:
                if not _conflicts(store.fielddefs, typs):
                    self.undecodable[conn.id] = f"cannot register definition: {_first_line(err)}"
                    return
                # A late connection that disagrees with the shared store: give it its own.
                store = _fresh_store(conn.encoding, typs, light=_complete(typs, [msgtype]))
                try:
                    store.register(typs)
                except TypesysError as err2:
                    self.undecodable[conn.id] = f"cannot register definition: {_first_line(err2)}"
                    return
        if msgtype not in store.fielddefs:
            if not conn.msgdef.strip():
                self.undecodable[conn.id] = (
                    f"empty message definition and {msgtype!r} is not in the default "
                    f"{DEFAULT_STORES[conn.encoding].value} store"
                )
            else:
                self.undecodable[conn.id] = f"type not found: the definition does not define {msgtype!r}"
            return
        missing = _missing_type(store, msgtype)
        if missing is not None:
            self.undecodable[conn.id] = f"type not found: {msgtype!r} needs {missing!r}, defined nowhere"
            return
        if conn.encoding == "ros1" and conn.digest and not conn.msgdef.strip():
            try:
                have = store.generate_msgdef(msgtype)[1]
            except (TypesysError, KeyError):
                have = ""
            if have and have != conn.digest:
                self.undecodable[conn.id] = (
                    f"empty message definition and the default {msgtype!r} has another md5 "
                    f"({have} != {conn.digest})"
                )
                return
        func = store.deserialize_cdr if conn.encoding == "cdr" else store.deserialize_ros1
        self._entries[conn.id] = _Entry(store, msgtype, func)

    def add(self, connection: Connection) -> None:
        """Register one more connection (no-op for an id already known)."""
        self._build([connection])

    # -- queries --------------------------------------------------------------------------------

    def is_decodable(self, connection: Connection) -> bool:
        """Whether messages of ``connection`` can be deserialised (adds it when new)."""
        if connection.id not in self._connections:
            self.add(connection)
        return connection.id in self._entries

    def has_layout(self, connection: Connection, msgtype: str) -> bool:
        """Whether ``connection`` carries ``msgtype`` with exactly the default store's field layout.

        Fast paths that parse bytes directly rely on this; it is computed once per connection.
        """
        key = (connection.id, msgtype)
        known = self._layouts.get(key)
        if known is not None:
            return known
        result = False
        if connection.msgtype == msgtype and self.is_decodable(connection):
            reference = _reference_layout(connection.encoding, msgtype)
            store = self._entries[connection.id].store
            result = reference is not None and layout_of(store, msgtype) == reference
        self._layouts[key] = result
        return result

    def _entry(self, connection: Connection) -> _Entry:
        entry = self._entries.get(connection.id)
        if entry is None:
            if connection.id not in self._connections:
                self.add(connection)
                entry = self._entries.get(connection.id)
            if entry is None:
                reason = self.undecodable.get(connection.id, "unknown connection")
                raise DecodeError(f"topic {connection.topic!r} ({connection.msgtype}): {reason}")
        return entry

    def deserialize(self, msg: RawMessage) -> object:
        """Deserialise one message into a rosbags message object.

        Raises DecodeError naming the topic when the connection is undecodable or the payload does
        not match its type.
        """
        entry = self._entry(msg.connection)
        data = msg.data if isinstance(msg.data, memoryview) else memoryview(msg.data)
        try:
            return entry.deserialize(data, entry.msgtype)
        except (SerdeError, TypesysError, ValueError, IndexError, KeyError, UnicodeDecodeError) as err:
            raise DecodeError(
                f"topic {msg.connection.topic!r} ({entry.msgtype}): cannot deserialise message at "
                f"{msg.log_time_ns} ns: {_first_line(err)}"
            ) from err


# -- helpers ------------------------------------------------------------------------------------


def _first_line(err: BaseException) -> str:
    text = str(err).strip() or type(err).__name__
    return text.splitlines()[0][:200]


def _check_encoding(conn: Connection) -> str | None:
    if conn.encoding not in DEFAULT_STORES:
        return f"unsupported payload encoding {conn.encoding!r} (expected 'cdr' or 'ros1')"
    return None


def _parse_definition(conn: Connection) -> dict[str, Any]:
    """Parse the connection's embedded definition (``{}`` when it has none)."""
    if not conn.msgdef.strip():
        return {}
    fmt = conn.msgdef_format or ("ros1msg" if conn.encoding == "ros1" else "ros2msg")
    return _parse_text(conn.msgdef, conn.msgtype, fmt)


@functools.lru_cache(maxsize=256)
def _parse_text(text: str, msgtype: str, fmt: str) -> dict[str, Any]:
    """Parsed definitions by name (cached: bags repeat definitions across connections; read only)."""
    try:
        if fmt == "ros2idl":
            typs: dict[str, Any] = {}
            if text.startswith(f"{_SEPARATOR}IDL: "):
                for part in text.split(_SEPARATOR)[1:]:
                    _, idl = part.split("\n", 1)
                    typs.update(get_types_from_idl(idl))
            else:
                typs.update(get_types_from_idl(text))
            return typs
        if fmt not in {"ros1msg", "ros2msg"}:
            raise DecodeError(f"unsupported message definition format {fmt!r}")
        if _SERVICE_SPLIT.search(text):
            raise DecodeError("service-event schema with '---' (service definitions are not supported)")
        return dict(get_types_from_msg(text, msgtype))
    except _PARSE_ERRORS as err:
        raise DecodeError(f"cannot parse {fmt} definition: {_first_line(err)}") from err


def _same_fields(have: Any, new: Any) -> bool:
    return [(x[0].lower(), x[1]) for x in have[1]] == [(x[0].lower(), x[1]) for x in new[1]]


def _conflicts(have: Mapping[str, Any], typs: Mapping[str, Any]) -> bool:
    return any(name in have and not _same_fields(have[name], fields) for name, fields in typs.items())


def _fresh_store(encoding: str, typs: Mapping[str, Any], *, light: bool) -> Typestore:
    """A store for the definitions ``typs``: the builtin types only (``light``, for definitions that
    are complete, see :func:`_complete`) or the default store of ``encoding``, with every type
    ``typs`` redefine removed (they win)."""
    store = get_typestore(Stores.EMPTY if light else DEFAULT_STORES[encoding])
    for name, fields in typs.items():
        have = store.fielddefs.get(name)
        if have is not None and not _same_fields(have, fields):
            del store.fielddefs[name]
            del store.types[name]
    return store


@functools.cache
def _builtin_fielddefs() -> Mapping[str, Any]:
    """Field definitions of the types every store has (``builtin_interfaces`` Time and Duration)."""
    return dict(get_typestore(Stores.EMPTY).fielddefs)


def _own_fielddefs(store: Typestore) -> dict[str, Any]:
    """The definitions registered into a store that started with the builtin types only."""
    builtin = _builtin_fielddefs()
    return {k: v for k, v in store.fielddefs.items() if builtin.get(k) != v}


def _complete(typs: Mapping[str, Any], msgtypes: Sequence[str]) -> bool:
    """Whether ``msgtypes`` (at least one) and every type they refer to are defined by ``typs`` or
    builtin, so that no default store is needed for them."""
    defs = {**_builtin_fielddefs(), **typs}
    return bool(msgtypes) and all(_missing_type(defs, t) is None for t in msgtypes)


def _missing_type(store: Typestore | Mapping[str, Any], msgtype: str) -> str | None:
    """The first type ``msgtype`` refers to (itself included) that ``store`` (or a mapping of field
    definitions) lacks, or ``None``."""
    fielddefs: Mapping[str, Any] = store if isinstance(store, Mapping) else store.fielddefs
    todo, seen = [msgtype], set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        entry = fielddefs.get(name)
        if entry is None:
            return name
        for _, desc in entry[1]:
            while desc[0] in {Nodetype.ARRAY, Nodetype.SEQUENCE}:
                desc = desc[1][0]
            if desc[0] == Nodetype.NAME:
                todo.append(desc[1])
    return None


def layout_of(store: Typestore, msgtype: str, _depth: int = 0) -> Layout:
    """``msgtype`` flattened to nested tuples: ``((field, ("base", type, bound)), ...)``.

    Two types with equal layouts have the same wire format and field names.
    """
    if _depth > 32:
        raise DecodeError(f"type {msgtype!r} nests deeper than 32 levels")
    out: list[Any] = []
    for name, desc in store.fielddefs[msgtype][1]:
        out.append((name.lower(), _node_layout(store, desc, _depth)))
    return tuple(out)


def _node_layout(store: Typestore, desc: Any, depth: int) -> Any:
    kind, arg = desc
    if kind == Nodetype.BASE:
        return ("base", *arg)
    if kind == Nodetype.NAME:
        return ("msg", layout_of(store, arg, depth + 1))
    sub, count = arg
    return ("array" if kind == Nodetype.ARRAY else "sequence", count, _node_layout(store, sub, depth))


def _stamped_layouts() -> dict[tuple[str, str], Layout]:
    """The default stores' layouts of the stamped types that decoders parse bytes of directly
    (WrenchStamped, PoseStamped, PointCloud2), written out so that checking a bag against them needs
    no default store (a test compares them with the stores')."""
    def base(name: str, kind: str) -> Any:
        return (name, ("base", kind, 0))

    def floats(*names: str) -> Any:
        return ("msg", tuple(base(n, "float64") for n in names))

    stamp = ("stamp", ("msg", (base("sec", "int32"), base("nanosec", "uint32"))))
    frame = base("frame_id", "string")
    headers = {"cdr": (stamp, frame), "ros1": (base("seq", "uint32"), stamp, frame)}
    point_field = ("msg", (base("name", "string"), base("offset", "uint32"), base("datatype", "uint8"),
                           base("count", "uint32")))
    bodies = {
        "geometry_msgs/msg/WrenchStamped": (("wrench", ("msg", (("force", floats("x", "y", "z")),
                                                                ("torque", floats("x", "y", "z"))))),),
        "geometry_msgs/msg/PoseStamped": (("pose", ("msg", (("position", floats("x", "y", "z")),
                                                            ("orientation", floats("x", "y", "z", "w"))))),),
        "sensor_msgs/msg/PointCloud2": (
            base("height", "uint32"), base("width", "uint32"), ("fields", ("sequence", 0, point_field)),
            base("is_bigendian", "bool"), base("point_step", "uint32"), base("row_step", "uint32"),
            ("data", ("sequence", 0, ("base", "uint8", 0))), base("is_dense", "bool"),
        ),
    }
    return {(enc, msgtype): (("header", ("msg", header)), *body)
            for enc, header in headers.items() for msgtype, body in bodies.items()}


@functools.lru_cache(maxsize=64)
def _reference_layout(encoding: str, msgtype: str) -> Layout | None:
    """The default store's layout of ``msgtype`` (``None`` when the store lacks it)."""
    known = _stamped_layouts().get((encoding, msgtype))
    if known is not None:
        return known
    store = get_typestore(DEFAULT_STORES[encoding])
    return layout_of(store, msgtype) if msgtype in store.fielddefs else None
