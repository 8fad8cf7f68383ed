"""Message type -> decoder: the one place that says which types the workbench decodes."""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal, TypeAlias

from workbench.decode.message_types import MessageTypes, normalize_msgtype
from workbench.decode.pointcloud2 import POINTCLOUD2, decode_pointcloud2
from workbench.decode.pose import POSE_STAMPED, decode_pose
from workbench.decode.records import PointCloud, Pose, Transform, Wrench
from workbench.decode.tf import TF_MESSAGE, TF_MESSAGE_LEGACY, decode_tf
from workbench.decode.wrench import WRENCH_STAMPED, decode_wrench
from workbench.io.types import RawMessage

__all__ = [
    "DECODED_TYPES",
    "DECODERS",
    "KINDS",
    "Decoded",
    "Decoder",
    "MessageKind",
    "RecordKind",
    "decoder_for",
    "message_kind",
]

Decoded: TypeAlias = PointCloud | Wrench | Pose | list[Transform]
Decoder: TypeAlias = Callable[[RawMessage, MessageTypes], Decoded]
"""A decoder takes one raw message and the bag's :class:`MessageTypes`."""

RecordKind: TypeAlias = Literal["cloud", "wrench", "tf", "pose"]
"""What a decoded message becomes: a point cloud, a wrench sample, transforms, a pose."""


@dataclass(frozen=True)
class MessageKind:
    """A decoded message type: the record ``kind``, its ``decode``r, and ``decode_geometry``, the
    cheaper decoder of what perception needs (clouds: xyz only, no intensity or colour)."""

    kind: RecordKind
    decode: Decoder
    decode_geometry: Decoder


def _kind(kind: RecordKind, decode: Decoder, geometry: Decoder | None = None) -> MessageKind:
    return MessageKind(kind, decode, geometry or decode)


_CLOUD_XYZ: Decoder = functools.partial(decode_pointcloud2, extra_fields=False)

KINDS: Mapping[str, MessageKind] = MappingProxyType(
    {
        POINTCLOUD2: _kind("cloud", decode_pointcloud2, _CLOUD_XYZ),
        WRENCH_STAMPED: _kind("wrench", decode_wrench),
        TF_MESSAGE: _kind("tf", decode_tf),
        TF_MESSAGE_LEGACY: _kind("tf", decode_tf),
        POSE_STAMPED: _kind("pose", decode_pose),
    }
)
"""Every message type the workbench decodes (``pkg/msg/Type``), and what it becomes."""

DECODERS: Mapping[str, Decoder] = MappingProxyType({t: k.decode for t, k in KINDS.items()})

DECODED_TYPES: frozenset[str] = frozenset(KINDS)
"""Message types (``pkg/msg/Type``) that have a decoder."""


def message_kind(msgtype: str) -> MessageKind | None:
    """What ``msgtype`` (``pkg/msg/Type`` or ROS 1 ``pkg/Type``) decodes to, or ``None``."""
    return KINDS.get(normalize_msgtype(msgtype))


def decoder_for(msgtype: str) -> Decoder | None:
    """The decoder for ``msgtype`` (``pkg/msg/Type`` or ROS 1 ``pkg/Type``), or ``None``."""
    kind = message_kind(msgtype)
    return kind.decode if kind is not None else None
