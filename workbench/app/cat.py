"""The cat use case: a bag's messages, decoded, as plain data (``workbench cat``, like ``mcap cat --json``).

:func:`cat_bag` opens a bag of any format the readers support, deserialises the messages of the
chosen topics with the bag's :class:`~workbench.decode.MessageTypes` (the rosbags typestore built from
its embedded definitions, as ingest uses) and hands each one, in log-time order, to ``on_message`` as a
:class:`CatRecord` whose ``message`` is JSON-ready plain data (:func:`plain_message`). A topic whose
type cannot be decoded is one warning and is skipped; a topic the bag does not have is a
:class:`~workbench.core.UsageError` listing the bag's topics.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from workbench.app.outcome import Outcome
from workbench.core import DecodeError, UsageError
from workbench.decode import MessageTypes
from workbench.io import Connection, open_bag

__all__ = ["BYTES_HEAD", "LONG_ARRAY", "CatRecord", "CatResult", "cat_bag", "plain_message"]

BYTES_HEAD = 16
"""Bytes shown (as hex) of a summarised byte array."""

LONG_ARRAY = 64
"""Numeric arrays longer than this are summarised (length, dtype, first values) unless ``full``."""

_HEAD_VALUES = 8


@dataclass(frozen=True)
class CatRecord:
    """One decoded message: its topic, log time (integer ns), type and fields as plain data."""

    topic: str
    log_time_ns: int
    msgtype: str
    message: dict[str, Any]

    def as_dict(self) -> dict[str, Any]:
        """The object ``workbench cat`` prints as one JSON line."""
        return {"topic": self.topic, "log_time_ns": self.log_time_ns, "msgtype": self.msgtype,
                "message": self.message}


@dataclass(frozen=True)
class CatResult:
    """How a cat ended: messages handed out, the topics skipped as undecodable, damage.

    ``skipped`` says whether messages were left out because they could not be decoded (a topic of an
    undecodable type that announces messages, or payloads that did not deserialise)."""

    n_messages: int
    undecodable_topics: tuple[str, ...]
    skipped: bool
    damaged: bool

    @property
    def outcome(self) -> Outcome:
        """``failed`` when messages were skipped and none could be decoded, ``partial`` when the bag is
        damaged, else ``ok``."""
        if self.skipped and not self.n_messages:
            return "failed"
        return "partial" if self.damaged else "ok"


def _float(value: float) -> float | str:
    """A float JSON can hold: NaN and the infinities as the strings ``NaN``, ``Infinity``, ``-Infinity``
    (what ``float()`` reads back), since strict JSON has no literal for them."""
    if math.isfinite(value):
        return value
    return "NaN" if math.isnan(value) else ("Infinity" if value > 0 else "-Infinity")


def _array(values: np.ndarray[Any, Any], full: bool) -> object:
    if values.dtype.kind in "iu" and values.dtype.itemsize == 1 and not full:
        raw = np.ascontiguousarray(values).view(np.uint8)
        return {"bytes": int(raw.size), "head": raw[:BYTES_HEAD].tobytes().hex()}
    if values.size > LONG_ARRAY and not full:
        head = values.reshape(-1)[:_HEAD_VALUES].tolist()
        return {"length": int(values.size), "dtype": str(values.dtype),
                "head": [_plain(v, full) for v in head]}
    return [_plain(v, full) for v in values.tolist()]


def _plain(value: object, full: bool) -> object:
    if isinstance(value, bool | int | str) or value is None:
        return value
    if isinstance(value, float):
        return _float(value)
    if isinstance(value, np.ndarray):
        return _array(value, full)
    if isinstance(value, np.generic):
        return _plain(value.item(), full)
    if isinstance(value, bytes | bytearray | memoryview):
        return _array(np.frombuffer(bytes(value), dtype=np.uint8), full)
    if isinstance(value, list | tuple):
        return [_plain(v, full) for v in value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return plain_message(value, full=full)
    return str(value)


def plain_message(message: object, *, full: bool = False) -> dict[str, Any]:
    """A deserialised (rosbags) message as nested plain data, field by field.

    Numbers, strings and booleans stay as they are (NaN and infinities become the strings ``NaN``,
    ``Infinity``, ``-Infinity``); nested messages become objects; arrays become lists. Unless ``full``,
    byte arrays (``uint8[]``/``int8[]``, e.g. a PointCloud2's ``data``) become ``{"bytes": N, "head":
    hex of the first 16}`` and other numeric arrays longer than :data:`LONG_ARRAY` ``{"length": N,
    "dtype": ..., "head": [first 8]}``."""
    return {f.name: _plain(getattr(message, f.name), full)
            for f in dataclasses.fields(message)  # type: ignore[arg-type]
            if not _is_constant(f)}


def _is_constant(field: dataclasses.Field[Any]) -> bool:
    """Whether a message class's field is a constant (``ClassVar``: ``INT8 = 1``, ``__msgtype__``), which
    rosbags' generated classes annotate as text that :mod:`dataclasses` takes for a field."""
    kind = field.type if isinstance(field.type, str) else getattr(field.type, "__name__", "")
    return kind.startswith(("ClassVar", "typing.ClassVar")) or typing.get_origin(field.type) is ClassVar


def _chosen(path: Path, connections: Sequence[Connection], topics: Sequence[str]) -> list[Connection]:
    """The connections of ``topics`` (every connection when empty); a UsageError for an unknown topic."""
    if not topics:
        return list(connections)
    have = sorted({c.topic for c in connections})
    unknown = [t for t in dict.fromkeys(topics) if t not in have]
    if unknown:
        listed = ", ".join(have) if have else "none"
        raise UsageError(f"{path}: no topic {', '.join(map(repr, unknown))} in the bag; its topics: {listed}")
    wanted = set(topics)
    return [c for c in connections if c.topic in wanted]


def cat_bag(path: Path, topics: Sequence[str] = (), *, limit: int | None = None, full: bool = False,
            on_message: Callable[[CatRecord], None], on_warning: Callable[[str], None] | None = None,
            ) -> CatResult:
    """Decode the messages of ``topics`` (every topic when empty) of the bag at ``path`` in log-time
    order and hand each to ``on_message``; stop after ``limit`` messages (all of them when None).

    A topic whose type cannot be decoded, or whose payloads do not deserialise, is one line to
    ``on_warning`` (once per topic) and its messages are skipped; so are the bag's health warnings,
    told at the end.

    Raises:
        BagError: the bag cannot be opened.
        UsageError: a topic is not in the bag (the message lists the bag's topics), or ``limit`` < 0.
    """
    if limit is not None and limit < 0:
        raise UsageError(f"--limit must be 0 or more; got {limit}")
    warn = on_warning or (lambda _text: None)
    warned: set[str] = set()

    def warn_topic(topic: str, text: str) -> None:
        if topic not in warned:
            warned.add(topic)
            warn(text)

    n_out = 0
    skipped = False
    with open_bag(path) as reader:
        types = MessageTypes(reader.connections)
        chosen = _chosen(path, reader.connections, topics)
        readable = [c for c in chosen if types.is_decodable(c)]
        for con in chosen:
            if con not in readable:
                skipped = skipped or con.n_announced != 0
                warn_topic(con.topic, f"topic {con.topic} ({con.msgtype}): not decodable, skipped: "
                                      f"{types.undecodable.get(con.id, 'unknown type')}")
        if readable and limit != 0:
            for raw in reader.messages(readable):
                try:
                    decoded = types.deserialize(raw)
                except DecodeError as err:
                    skipped = True
                    warn_topic(raw.connection.topic, f"{err}; skipping the topic's undecodable messages")
                    continue
                on_message(CatRecord(raw.connection.topic, raw.log_time_ns, raw.connection.msgtype,
                                     plain_message(decoded, full=full)))
                n_out += 1
                if limit is not None and n_out >= limit:
                    break
        for text in reader.health.warnings:
            warn(f"{path}: {text}")
        return CatResult(n_out, tuple(sorted(warned)), skipped, reader.health.damaged)
