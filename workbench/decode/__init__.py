"""decode: raw message bytes -> typed records (PointCloud, Wrench, Transform, Pose).

``MessageTypes`` is built per bag from its connections; ``decoder_for(msgtype)`` picks the decoder
for a message type; ``TransformBuffer`` answers frame lookups from decoded ``/tf`` records.
"""

from workbench.decode.message_types import DEFAULT_STORES, MessageTypes, normalize_msgtype
from workbench.decode.pointcloud2 import (
    POINTFIELD_DTYPES,
    PointFieldSpec,
    decode_pointcloud2,
    pointcloud_from_buffer,
    pointcloud_from_ros,
    xyz_bounds,
)
from workbench.decode.pose import decode_pose, pose_from_ros
from workbench.decode.records import PointCloud, Pose, TimeSource, Transform, Wrench
from workbench.decode.registry import (
    DECODED_TYPES,
    DECODERS,
    KINDS,
    Decoded,
    Decoder,
    MessageKind,
    RecordKind,
    decoder_for,
    message_kind,
)
from workbench.decode.stamp import TimeSourceChoice, choose_stamp, choose_stamps, resolve_stamp, stamp_to_ns
from workbench.decode.tf import (
    TransformBuffer,
    decode_tf,
    invert_transform,
    matrix_to_quaternion,
    quaternion_to_matrix,
    slerp,
    transform_to_matrix,
)
from workbench.decode.wrench import (
    WRENCH_STAMPED,
    WrenchBatch,
    decode_wrench,
    decode_wrench_batch,
    implausible_wrench,
    split_wrench_batch,
    wrench_from_ros,
)

__all__ = [
    "DECODED_TYPES",
    "DECODERS",
    "DEFAULT_STORES",
    "KINDS",
    "POINTFIELD_DTYPES",
    "WRENCH_STAMPED",
    "Decoded",
    "Decoder",
    "MessageKind",
    "MessageTypes",
    "PointCloud",
    "PointFieldSpec",
    "Pose",
    "RecordKind",
    "TimeSource",
    "TimeSourceChoice",
    "Transform",
    "TransformBuffer",
    "Wrench",
    "WrenchBatch",
    "choose_stamp",
    "choose_stamps",
    "decode_pointcloud2",
    "decode_pose",
    "decode_tf",
    "decode_wrench",
    "decode_wrench_batch",
    "decoder_for",
    "implausible_wrench",
    "invert_transform",
    "matrix_to_quaternion",
    "message_kind",
    "normalize_msgtype",
    "pointcloud_from_buffer",
    "pointcloud_from_ros",
    "pose_from_ros",
    "quaternion_to_matrix",
    "resolve_stamp",
    "slerp",
    "split_wrench_batch",
    "stamp_to_ns",
    "transform_to_matrix",
    "wrench_from_ros",
    "xyz_bounds",
]
