"""TF: decoding /tf messages, and frame lookups through the tree with known answers."""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore
from scipy.spatial.transform import Rotation

from workbench.core.errors import DecodeError
from workbench.decode import (
    MessageTypes,
    Transform,
    TransformBuffer,
    decode_tf,
    invert_transform,
    quaternion_to_matrix,
    slerp,
    transform_to_matrix,
)
from workbench.io.types import Connection, RawMessage

S45 = math.sin(math.pi / 8)  # quaternion of 45 degrees about z: (0, 0, sin 22.5, cos 22.5)
Q_IDENTITY = (0.0, 0.0, 0.0, 1.0)
Q_Z90 = (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4))


def _tf(parent: str, child: str, xyz: tuple[float, float, float], q: tuple[float, ...] = Q_IDENTITY,
        stamp_ns: int = 0, static: bool = False) -> Transform:  # fmt: skip
    return Transform(stamp_ns, parent, child, xyz, (q[0], q[1], q[2], q[3]), static)


def _point(matrix: np.ndarray, p: tuple[float, float, float]) -> np.ndarray:
    return (matrix @ np.array([*p, 1.0]))[:3]


@pytest.fixture
def arm() -> TransformBuffer:
    """world -static-> base -dynamic-> arm -static-> tool, and base -static-> camera."""
    return TransformBuffer(
        [
            _tf("world", "base", (1.0, 0.0, 0.0), static=True),
            _tf("base", "arm", (0.0, 0.0, 0.0), Q_IDENTITY, stamp_ns=0),
            _tf("base", "arm", (0.0, 0.0, 2.0), Q_Z90, stamp_ns=10),
            _tf("arm", "tool", (1.0, 0.0, 0.0), static=True),
            _tf("base", "camera", (0.0, 1.0, 0.0), static=True),
        ]
    )


def test_chain_lookup_interpolates_translation_and_slerps_rotation(arm: TransformBuffer) -> None:
    tool_in_world = arm.lookup("world", "tool", 5)
    c = math.cos(math.pi / 4)
    np.testing.assert_allclose(_point(tool_in_world, (0.0, 0.0, 0.0)), [1.0 + c, c, 1.0], atol=1e-12)
    np.testing.assert_allclose(tool_in_world[:3, :3], Rotation.from_euler("z", 45, degrees=True).as_matrix(),
                               atol=1e-12)  # fmt: skip


def test_lookup_the_other_way_is_the_inverse(arm: TransformBuffer) -> None:
    np.testing.assert_allclose(arm.lookup("tool", "world", 3) @ arm.lookup("world", "tool", 3), np.eye(4),
                               atol=1e-12)  # fmt: skip


def test_outside_the_samples_the_nearest_one_is_used(arm: TransformBuffer) -> None:
    np.testing.assert_allclose(_point(arm.lookup("world", "tool", -100), (0.0, 0.0, 0.0)), [2.0, 0.0, 0.0])
    np.testing.assert_allclose(_point(arm.lookup("world", "tool", 100), (0.0, 0.0, 0.0)), [1.0, 1.0, 2.0],
                               atol=1e-12)  # fmt: skip


def test_sibling_frames_compose_through_their_common_parent(arm: TransformBuffer) -> None:
    tool_in_camera = arm.lookup("camera", "tool", 10)
    np.testing.assert_allclose(_point(tool_in_camera, (0.0, 0.0, 0.0)), [0.0, 0.0, 2.0], atol=1e-12)


def test_a_frame_in_itself_is_the_identity(arm: TransformBuffer) -> None:
    np.testing.assert_array_equal(arm.lookup("arm", "arm", 5), np.eye(4))


def test_leading_slashes_of_legacy_frame_ids_are_ignored(arm: TransformBuffer) -> None:
    np.testing.assert_allclose(arm.lookup("/world", "/tool", 5), arm.lookup("world", "tool", 5))


def test_unconnected_frames_raise(arm: TransformBuffer) -> None:
    arm.add(_tf("odom", "robot", (0.0, 0.0, 0.0), static=True))
    with pytest.raises(DecodeError, match="'world' and 'robot' are not connected"):
        arm.lookup("world", "robot", 0)
    assert not arm.can_transform("world", "robot", 0)
    assert arm.can_transform("world", "camera", 0)


def test_unknown_frame_raises(arm: TransformBuffer) -> None:
    with pytest.raises(DecodeError, match="frame 'lidar' is not in the transform tree"):
        arm.lookup("world", "lidar", 0)


def test_samples_added_out_of_order_are_sorted() -> None:
    buf = TransformBuffer(
        [_tf("a", "b", (10.0, 0.0, 0.0), stamp_ns=10), _tf("a", "b", (0.0, 0.0, 0.0), stamp_ns=0)]
    )
    np.testing.assert_allclose(_point(buf.lookup("a", "b", 2), (0.0, 0.0, 0.0)), [2.0, 0.0, 0.0])
    buf.add(_tf("a", "b", (4.0, 0.0, 0.0), stamp_ns=1))
    np.testing.assert_allclose(_point(buf.lookup("a", "b", 2), (0.0, 0.0, 0.0)), [4.0 + 6.0 / 9.0, 0.0, 0.0])


def test_zero_quaternion_is_rejected() -> None:
    with pytest.raises(DecodeError, match="quaternion is zero"):
        TransformBuffer([_tf("a", "b", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))])


# -- rotation helpers ---------------------------------------------------------------------------

quaternions = st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda q: sum(v * v for v in q) > 1e-3)


@given(q=quaternions)
@settings(max_examples=100, deadline=None)
def test_quaternion_to_matrix_agrees_with_scipy_and_is_a_rotation(q: tuple[float, ...]) -> None:
    m = quaternion_to_matrix(q)
    np.testing.assert_allclose(m, Rotation.from_quat(q).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(m) == pytest.approx(1.0)


def test_quaternion_to_matrix_is_vectorised() -> None:
    out = quaternion_to_matrix([Q_IDENTITY, Q_Z90])
    assert out.shape == (2, 3, 3)
    np.testing.assert_allclose(out[1], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)


def test_slerp_halfway_is_half_the_angle_and_takes_the_short_arc() -> None:
    np.testing.assert_allclose(
        slerp(Q_IDENTITY, Q_Z90, 0.5), [0.0, 0.0, S45, math.cos(math.pi / 8)], atol=1e-12
    )
    negated = tuple(-v for v in Q_Z90)
    np.testing.assert_allclose(
        slerp(Q_IDENTITY, negated, 0.5), [0.0, 0.0, S45, math.cos(math.pi / 8)], atol=1e-12
    )
    np.testing.assert_allclose(slerp(Q_IDENTITY, Q_Z90, 1.0), Q_Z90, atol=1e-12)


def test_invert_transform_undoes_it() -> None:
    m = transform_to_matrix((1.0, 2.0, 3.0), (0.1, 0.2, 0.3, 0.9))
    np.testing.assert_allclose(invert_transform(m) @ m, np.eye(4), atol=1e-12)


# -- decoding -----------------------------------------------------------------------------------

TF2 = "tf2_msgs/msg/TFMessage"


def _tf_message(store: Typestore, typename: str) -> Any:
    t = store.types
    has_seq = "seq" in [f[0] for f in store.fielddefs["std_msgs/msg/Header"][1]]

    def stamped(parent: str, child: str, x: float, nanosec: int) -> Any:
        header: dict[str, Any] = {
            "stamp": t["builtin_interfaces/msg/Time"](sec=2, nanosec=nanosec),
            "frame_id": parent,
        }
        if has_seq:
            header["seq"] = 0
        return t["geometry_msgs/msg/TransformStamped"](
            header=t["std_msgs/msg/Header"](**header),
            child_frame_id=child,
            transform=t["geometry_msgs/msg/Transform"](
                translation=t["geometry_msgs/msg/Vector3"](x=x, y=0.0, z=0.0),
                rotation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            ),
        )

    return t[typename](transforms=[stamped("map", "odom", 1.0, 3), stamped("odom", "base_link", 2.0, 4)])


@pytest.mark.parametrize(("topic", "static"), [("/tf", False), ("/tf_static", True)])
def test_tf_message_decodes_every_transform_and_knows_static_from_the_topic(
    humble: Typestore, topic: str, static: bool
) -> None:
    conn = Connection(1, topic, TF2, "cdr")
    msg = RawMessage(conn, 0, humble.serialize_cdr(_tf_message(humble, TF2), TF2))
    types = MessageTypes([conn])
    got = decode_tf(msg, types)
    assert got == [
        Transform(2_000_000_003, "map", "odom", (1.0, 0.0, 0.0), Q_IDENTITY, static),
        Transform(2_000_000_004, "odom", "base_link", (2.0, 0.0, 0.0), Q_IDENTITY, static),
    ]
    assert all(t.static for t in decode_tf(msg, types, static=True))


LEGACY_DEF = (
    "geometry_msgs/TransformStamped[] transforms\n"
    f"{'=' * 80}\nMSG: geometry_msgs/TransformStamped\n"
    "Header header\nstring child_frame_id\nTransform transform\n"
    f"{'=' * 80}\nMSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n"
    f"{'=' * 80}\nMSG: geometry_msgs/Transform\nVector3 translation\nQuaternion rotation\n"
    f"{'=' * 80}\nMSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
    f"{'=' * 80}\nMSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
)


def test_legacy_ros1_tf_message_decodes() -> None:
    legacy = "tf/msg/tfMessage"
    writer = get_typestore(Stores.ROS1_NOETIC)
    writer.register(get_types_from_msg(LEGACY_DEF, legacy))
    conn = Connection(0, "/tf", legacy, "ros1", LEGACY_DEF, "ros1msg")
    got = decode_tf(
        RawMessage(conn, 0, writer.serialize_ros1(_tf_message(writer, legacy), legacy)), MessageTypes([conn])
    )
    assert [(t.parent_frame, t.child_frame, t.translation_m[0], t.static) for t in got] == [
        ("map", "odom", 1.0, False),
        ("odom", "base_link", 2.0, False),
    ]


def test_another_type_is_not_decoded_as_tf() -> None:
    conn = Connection(1, "/tf", "std_msgs/msg/String", "cdr")
    with pytest.raises(DecodeError, match="expected tf2_msgs/msg/TFMessage"):
        decode_tf(RawMessage(conn, 0, b""), MessageTypes([conn]))


# -- real bags ----------------------------------------------------------------------------------


def _buffer_from(path: Path, read_raw: Callable[..., Any]) -> tuple[TransformBuffer, list[Transform]]:
    conns, messages = read_raw(path)
    types = MessageTypes(conns)
    transforms = [
        t for m in messages if m.connection.msgtype in {TF2, "tf/msg/tfMessage"} for t in decode_tf(m, types)
    ]
    return TransformBuffer(transforms), transforms


@pytest.mark.realbags
def test_real_ros1_arm_chain_reaches_the_probe_from_the_vicon_object(
    realbag: Callable[[str], Path], read_raw: Callable[..., Any]
) -> None:
    buf, transforms = _buffer_from(realbag("ros1-pnpush-netft/ft_test.bag"), read_raw)
    mid = (min(t.stamp_ns for t in transforms) + max(t.stamp_ns for t in transforms)) // 2
    probe_in_object = buf.lookup("/objworld", "link_probe", mid)
    np.testing.assert_allclose(
        probe_in_object @ buf.lookup("link_probe", "objworld", mid), np.eye(4), atol=1e-9
    )
    np.testing.assert_allclose(probe_in_object[:3, :3] @ probe_in_object[:3, :3].T, np.eye(3), atol=1e-9)


@pytest.mark.realbags
def test_real_legacy_tf_bag_relates_the_two_turtles(
    realbag: Callable[[str], Path], read_raw: Callable[..., Any]
) -> None:
    buf, transforms = _buffer_from(realbag("ros1-rosbagjs-fixtures/example.bag"), read_raw)
    last = max(t.stamp_ns for t in transforms)
    turtle2_in_turtle1 = buf.lookup("turtle1", "turtle2", last)
    world_t1 = buf.lookup("world", "turtle1", last)
    world_t2 = buf.lookup("world", "turtle2", last)
    np.testing.assert_allclose(world_t1 @ turtle2_in_turtle1, world_t2, atol=1e-9)
    assert "carrot" in buf.frames


_FRAMES = ("base", "/base", "arm", "camera", "odom")


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 40), st.sampled_from(_FRAMES), st.sampled_from(_FRAMES),
                          st.booleans(), st.sampled_from(["ok", "ok", "ok", "zero", "nan", "inf"]),
                          st.floats(-3, 3)), min_size=1, max_size=40))
def test_adding_columns_builds_the_buffer_that_adding_row_by_row_builds(rows: list[Any]) -> None:
    """Bulk add (stored tf rows) and one add per row: the same lookups everywhere, the same refusals."""
    transforms = []
    for stamp, parent, child, static, kind, x in rows:
        q = {"ok": (0.0, math.sin(x / 2), 0.0, math.cos(x / 2)), "zero": (0.0, 0.0, 0.0, 0.0),
             "nan": (math.nan, 0.0, 0.0, 1.0), "inf": Q_IDENTITY}[kind]
        xyz = (math.inf if kind == "inf" else x, 0.5, -x)
        transforms.append(_tf(parent, child, xyz, q, stamp_ns=stamp * 5, static=static))
    one_by_one, refused_one = TransformBuffer(), []
    for i, t in enumerate(transforms):
        try:
            one_by_one.add(t)
        except DecodeError as err:
            refused_one.append((i, str(err)))
    bulk = TransformBuffer()
    refused = bulk.add_columns([t.stamp_ns for t in transforms], [t.parent_frame for t in transforms],
                               [t.child_frame for t in transforms], [t.static for t in transforms],
                               np.array([t.translation_m for t in transforms]),
                               np.array([t.rotation_xyzw for t in transforms]))
    assert [(i, str(err)) for i, _, err in refused] == refused_one
    assert bulk.frames == one_by_one.frames
    for a in sorted(one_by_one.frames):
        for b in sorted(one_by_one.frames):
            for at in (-3, 0, 7, 12, 199, 500):
                try:
                    want = one_by_one.lookup(a, b, at)
                except DecodeError as err:
                    with pytest.raises(DecodeError, match=re.escape(str(err))):
                        bulk.lookup(a, b, at)
                    continue
                assert np.array_equal(bulk.lookup(a, b, at), want)
