"""Message type -> decoder: the one place that says which types the workbench decodes."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import TypeAlias

from workbench.decode.message_types import MessageTypes, normalize_msgtype
from workbench.decode.pointcloud2 import POINTCLOUD2, decode_pointcloud2
from workbench.decode.pose import POSE_STAMPED, decode_pose
from workbench.decode.records import PointCloud, Pose, Transform, Wrench
from workbench.decode.tf import TF_MESSAGE, TF_MESSAGE_LEGACY, decode_tf
from workbench.decode.wrench import WRENCH_STAMPED, decode_wrench
from workbench.io.types import RawMessage

__all__ = ["DECODED_TYPES", "DECODERS", "Decoded", "Decoder", "decoder_for"]

Decoded: TypeAlias = PointCloud | Wrench | Pose | list[Transform]
Decoder: TypeAlias = Callable[[RawMessage, MessageTypes], Decoded]
"""A decoder takes one raw message and the bag's :class:`MessageTypes`."""

DECODERS: Mapping[str, Decoder] = MappingProxyType(
    {
        POINTCLOUD2: decode_pointcloud2,
        WRENCH_STAMPED: decode_wrench,
        TF_MESSAGE: decode_tf,
        TF_MESSAGE_LEGACY: decode_tf,
        POSE_STAMPED: decode_pose,
    }
)

DECODED_TYPES: frozenset[str] = frozenset(DECODERS)
"""Message types (``pkg/msg/Type``) that have a decoder."""


def decoder_for(msgtype: str) -> Decoder | None:
    """The decoder for ``msgtype`` (``pkg/msg/Type`` or ROS 1 ``pkg/Type``), or ``None``."""
    return DECODERS.get(normalize_msgtype(msgtype))
