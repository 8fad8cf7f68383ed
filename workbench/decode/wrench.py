"""``geometry_msgs/WrenchStamped`` decoding, with a direct reader for the fixed wire layout."""

from __future__ import annotations

from typing import Any, Final

from workbench.core.errors import DecodeError
from workbench.decode.message_types import MessageTypes
from workbench.decode.records import Wrench
from workbench.decode.stamp import stamp_to_ns
from workbench.decode.wire import parse_stamped_doubles
from workbench.io.types import RawMessage

__all__ = ["WRENCH_STAMPED", "decode_wrench", "wrench_from_ros"]

WRENCH_STAMPED: Final = "geometry_msgs/msg/WrenchStamped"


def wrench_from_ros(msg: Any) -> Wrench:
    """A deserialised rosbags ``geometry_msgs/msg/WrenchStamped`` -> :class:`Wrench`."""
    f, t = msg.wrench.force, msg.wrench.torque
    return Wrench(
        header_stamp_ns=stamp_to_ns(msg.header.stamp.sec, msg.header.stamp.nanosec),
        frame_id=str(msg.header.frame_id),
        force_n=(float(f.x), float(f.y), float(f.z)),
        torque_nm=(float(t.x), float(t.y), float(t.z)),
    )


def decode_wrench(msg: RawMessage, types: MessageTypes) -> Wrench:
    """Decode one raw WrenchStamped (CDR or ROS 1): force in N, torque in N m.

    Connections whose definition has the standard layout are read straight from the bytes
    (header stamp, frame id, six float64); others, and bytes that do not fit, go through the
    generic deserialiser. Raises DecodeError naming the topic.
    """
    conn = msg.connection
    if types.has_layout(conn, WRENCH_STAMPED):
        parsed = parse_stamped_doubles(msg.data, conn.encoding, 6)
        if parsed is not None:
            stamp_ns, frame_id, v = parsed
            return Wrench(stamp_ns, frame_id, (v[0], v[1], v[2]), (v[3], v[4], v[5]))
    elif conn.msgtype != WRENCH_STAMPED:
        raise DecodeError(f"topic {conn.topic!r}: expected {WRENCH_STAMPED}, got {conn.msgtype}")
    return wrench_from_ros(types.deserialize(msg))
