"""``geometry_msgs/PoseStamped`` decoding, with a direct reader for the fixed wire layout."""

from __future__ import annotations

from typing import Any, Final

from workbench.core.errors import DecodeError
from workbench.decode.message_types import MessageTypes
from workbench.decode.records import Pose
from workbench.decode.stamp import stamp_to_ns
from workbench.decode.wire import parse_stamped_doubles
from workbench.io.types import RawMessage

__all__ = ["POSE_STAMPED", "decode_pose", "pose_from_ros"]

POSE_STAMPED: Final = "geometry_msgs/msg/PoseStamped"


def pose_from_ros(msg: Any) -> Pose:
    """A deserialised rosbags ``geometry_msgs/msg/PoseStamped`` -> :class:`Pose`."""
    p, q = msg.pose.position, msg.pose.orientation
    return Pose(
        header_stamp_ns=stamp_to_ns(msg.header.stamp.sec, msg.header.stamp.nanosec),
        frame_id=str(msg.header.frame_id),
        position_m=(float(p.x), float(p.y), float(p.z)),
        orientation_xyzw=(float(q.x), float(q.y), float(q.z), float(q.w)),
    )


def decode_pose(msg: RawMessage, types: MessageTypes) -> Pose:
    """Decode one raw PoseStamped (CDR or ROS 1): position in m, orientation as a quaternion xyzw.

    Raises DecodeError naming the topic.
    """
    conn = msg.connection
    if types.has_layout(conn, POSE_STAMPED):
        parsed = parse_stamped_doubles(msg.data, conn.encoding, 7)
        if parsed is not None:
            stamp_ns, frame_id, v = parsed
            return Pose(stamp_ns, frame_id, (v[0], v[1], v[2]), (v[3], v[4], v[5], v[6]))
    elif conn.msgtype != POSE_STAMPED:
        raise DecodeError(f"topic {conn.topic!r}: expected {POSE_STAMPED}, got {conn.msgtype}")
    return pose_from_ros(types.deserialize(msg))
