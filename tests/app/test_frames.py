"""The frame source: how a cloud reaches the robot frame, and the obstacle columns' one declaration."""

from __future__ import annotations

import dataclasses

import numpy as np

from workbench.app.frames import FramesConfig, FrameSource, TargetPoints, transform_buffer
from workbench.app.perception import OBSTACLE_FIELDS
from workbench.decode import Transform
from workbench.features import ObstacleFeatures
from workbench.io import Health
from workbench.store import TABLES


def _tf(parent: str, child: str, xyz: tuple[float, float, float], stamp_ns: int = 0,
        static: bool = False) -> Transform:
    return Transform(stamp_ns, parent, child, xyz, (0.0, 0.0, 0.0, 1.0), static)


def test_a_cloud_frame_the_tf_connects_uses_the_tf_and_another_uses_the_fallback_warned_once() -> None:
    health = Health()
    source = FrameSource(FramesConfig(), health)
    source.add_transforms([_tf("base_link", "cam", (1.0, 2.0, 3.0), static=True)])
    assert np.allclose(source.robot_matrix("cam", 5)[:3, 3], [1.0, 2.0, 3.0])
    for _ in range(3):
        assert np.array_equal(source.robot_matrix("other", 5), FramesConfig().fallback_matrix())
    assert len([w for w in health.warnings if "no tf from other" in w]) == 1


def test_stored_tf_rows_make_the_same_buffer_as_the_decoded_records() -> None:
    records = [_tf("odom", "base_link", (0.0, 0.0, 0.0), 0), _tf("odom", "base_link", (1.0, 0.0, 0.0), 10)]
    rows = [{"stamp_ns": t.stamp_ns, "parent_frame": t.parent_frame, "child_frame": t.child_frame,
             "static": t.static, "tx": t.translation_m[0], "ty": t.translation_m[1],
             "tz": t.translation_m[2], "qx": 0.0, "qy": 0.0, "qz": 0.0, "qw": 1.0} for t in records]
    buf = transform_buffer(rows)
    assert np.allclose(buf.lookup("odom", "base_link", 5)[:3, 3], [0.5, 0.0, 0.0])


def test_target_points_are_carried_into_the_base_at_the_push_when_the_base_moved() -> None:
    tf = transform_buffer([
        {"stamp_ns": s, "parent_frame": "odom", "child_frame": "base_link", "static": False, "tx": x,
         "ty": 0.0, "tz": 0.0, "qx": 0.0, "qy": 0.0, "qz": 0.0, "qw": 1.0}
        for s, x in ((0, 0.0), (10, 0.25))])
    points = TargetPoints(0, 0, "/cloud", 0, np.array([[1.0, 0.0, 0.0]]), np.array([0], np.int32))
    assert np.allclose(points.carried(tf, "base_link", 10), [[0.75, 0.0, 0.0]])  # the base came 25 cm closer
    assert np.allclose(points.carried(transform_buffer([]), "base_link", 10), [[1.0, 0.0, 0.0]])


def test_the_obstacle_columns_are_declared_once_by_the_store_and_produced_by_the_features() -> None:
    names = {f.name for f in dataclasses.fields(ObstacleFeatures)}
    assert set(OBSTACLE_FIELDS) <= names
    keys = {"run_id", "stamp_ns", "frame_index", "topic", "config_hash"}
    assert set(OBSTACLE_FIELDS) | keys == {c.name for c in TABLES["obstacles"].columns}
