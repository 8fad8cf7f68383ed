"""PoseStamped: position and orientation come out as written, in CDR and ROS 1."""

from __future__ import annotations

from typing import Any

import pytest
from rosbags.typesys.store import Typestore

from workbench.decode import MessageTypes, Pose, decode_pose, pose_from_ros
from workbench.io.types import Connection, RawMessage

POSE = "geometry_msgs/msg/PoseStamped"


def _pose(store: Typestore, frame_id: str) -> Any:
    t = store.types
    header: dict[str, Any] = {
        "stamp": t["builtin_interfaces/msg/Time"](sec=4, nanosec=5),
        "frame_id": frame_id,
    }
    if "seq" in [f[0] for f in store.fielddefs["std_msgs/msg/Header"][1]]:
        header["seq"] = 1
    return t[POSE](
        header=t["std_msgs/msg/Header"](**header),
        pose=t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=0.1, y=0.2, z=0.3),
            orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.6, w=0.8),
        ),
    )


@pytest.mark.parametrize("frame_id", ["", "ee", "tool0_link", "panda_hand_tcp"])
@pytest.mark.parametrize("encoding", ["cdr-le", "cdr-be", "ros1"])
def test_pose_stamped_decodes_in_every_encoding(
    humble: Typestore, noetic: Typestore, frame_id: str, encoding: str
) -> None:
    if encoding == "ros1":
        conn = Connection(1, "/ee_pose", POSE, "ros1")
        raw = noetic.serialize_ros1(_pose(noetic, frame_id), POSE)
    else:
        conn = Connection(1, "/ee_pose", POSE, "cdr")
        raw = humble.serialize_cdr(_pose(humble, frame_id), POSE, little_endian=encoding == "cdr-le")
    msg = RawMessage(conn, 0, raw)
    types = MessageTypes([conn])
    want = Pose(4_000_000_005, frame_id, (0.1, 0.2, 0.3), (0.0, 0.0, 0.6, 0.8))
    assert decode_pose(msg, types) == want
    assert pose_from_ros(types.deserialize(msg)) == want
