"""decoder_for: one mapping says which message types the workbench decodes."""

from __future__ import annotations

from workbench.decode import (
    DECODED_TYPES,
    decode_pointcloud2,
    decode_pose,
    decode_tf,
    decode_wrench,
    decoder_for,
)


def test_each_decoded_type_has_its_decoder() -> None:
    assert decoder_for("sensor_msgs/msg/PointCloud2") is decode_pointcloud2
    assert decoder_for("geometry_msgs/msg/WrenchStamped") is decode_wrench
    assert decoder_for("geometry_msgs/msg/PoseStamped") is decode_pose
    assert decoder_for("tf2_msgs/msg/TFMessage") is decode_tf
    assert decoder_for("tf/msg/tfMessage") is decode_tf


def test_ros1_style_names_find_the_same_decoder() -> None:
    assert decoder_for("geometry_msgs/WrenchStamped") is decode_wrench
    assert decoder_for("tf/tfMessage") is decode_tf


def test_other_types_have_no_decoder() -> None:
    assert decoder_for("std_msgs/msg/String") is None
    assert decoder_for("sensor_msgs/msg/Image") is None


def test_decoded_types_lists_exactly_the_mapped_types() -> None:
    assert frozenset(DECODED_TYPES) == {
        "sensor_msgs/msg/PointCloud2",
        "geometry_msgs/msg/WrenchStamped",
        "geometry_msgs/msg/PoseStamped",
        "tf2_msgs/msg/TFMessage",
        "tf/msg/tfMessage",
    }
    assert all(decoder_for(t) is not None for t in DECODED_TYPES)
