"""MessageTypes: a bag's embedded definitions decode its custom types; bad ones spoil only their topic."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from workbench.core.errors import DecodeError
from workbench.decode import MessageTypes, normalize_msgtype
from workbench.io.types import Connection, RawMessage

SEP = "=" * 80 + "\n"

# The study's custom messages, as rosbag2 embeds them: the top type first, then MSG: sections.
OBSTACLE_LIST_ROS2 = (
    "std_msgs/Header header\n"
    "rock_msgs/Obstacle[] obstacles\n"
    f"{SEP}MSG: rock_msgs/Obstacle\n"
    "geometry_msgs/Point position\n"
    "float64 width\nfloat64 height\nfloat64 length\nfloat64 volume\n"
    "geometry_msgs/Vector3[] surface_normals\n"
    "float64 shape\nbool outcrop_flag\n"
)  # geometry_msgs and std_msgs come from the default store: the bag leaves them out

OBSTACLE_LIST_ROS1 = (
    "Header header\nObstacle[] obstacles\n"
    f"{SEP}MSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n"
    f"{SEP}MSG: rock_msgs/Obstacle\ngeometry_msgs/Point position\nfloat64 width\nfloat64 height\n"
    "float64 length\nfloat64 volume\ngeometry_msgs/Vector3[] surface_normals\n"
    "float64 shape\nbool outcrop_flag\n"
    f"{SEP}MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
    f"{SEP}MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
)

OBSTACLE_LIST = "rock_msgs/msg/ObstacleList"


def _writer_store(base: Stores, text: str) -> Typestore:
    """The typestore the bag's writer had: defaults plus the custom types."""
    store = get_typestore(base)
    store.register(get_types_from_msg(text, OBSTACLE_LIST))
    return store


def _obstacle_list(store: Typestore) -> Any:
    t = store.types
    vec = t["geometry_msgs/msg/Vector3"]
    obstacle = t["rock_msgs/msg/Obstacle"](
        position=t["geometry_msgs/msg/Point"](x=1.0, y=2.0, z=3.0),
        width=0.5,
        height=0.25,
        length=0.75,
        volume=0.09375,
        surface_normals=[vec(x=0.0, y=0.0, z=1.0), vec(x=0.6, y=0.0, z=0.8)],
        shape=1e-12,
        outcrop_flag=True,
    )
    header_fields: dict[str, Any] = {
        "stamp": t["builtin_interfaces/msg/Time"](sec=10, nanosec=20),
        "frame_id": "map",
    }
    if "seq" in [f[0] for f in store.fielddefs["std_msgs/msg/Header"][1]]:
        header_fields["seq"] = 7
    return t[OBSTACLE_LIST](header=t["std_msgs/msg/Header"](**header_fields), obstacles=[obstacle])


def _assert_same_obstacles(got: Any, want: Any) -> None:
    assert got.header.frame_id == want.header.frame_id
    assert got.header.stamp.sec == want.header.stamp.sec
    (g,), (w,) = got.obstacles, want.obstacles
    assert (g.position.x, g.position.y, g.position.z) == (w.position.x, w.position.y, w.position.z)
    assert (g.width, g.height, g.length, g.volume, g.shape) == (
        w.width,
        w.height,
        w.length,
        w.volume,
        w.shape,
    )
    assert [(n.x, n.y, n.z) for n in g.surface_normals] == [(n.x, n.y, n.z) for n in w.surface_normals]
    assert g.outcrop_flag is True


def test_custom_cdr_type_decodes_from_its_embedded_definition_alone() -> None:
    writer = _writer_store(Stores.ROS2_HUMBLE, OBSTACLE_LIST_ROS2)
    want = _obstacle_list(writer)
    raw = writer.serialize_cdr(want, OBSTACLE_LIST)
    conn = Connection(3, "/obstacles", OBSTACLE_LIST, "cdr", OBSTACLE_LIST_ROS2, "ros2msg")
    types = MessageTypes([conn])
    assert types.undecodable == {}
    _assert_same_obstacles(types.deserialize(RawMessage(conn, 0, raw)), want)


def test_custom_ros1_type_decodes_from_its_embedded_definition_alone() -> None:
    writer = _writer_store(Stores.ROS1_NOETIC, OBSTACLE_LIST_ROS1)
    want = _obstacle_list(writer)
    raw = writer.serialize_ros1(want, OBSTACLE_LIST)
    conn = Connection(0, "/obstacles", OBSTACLE_LIST, "ros1", OBSTACLE_LIST_ROS1, "ros1msg")
    got = MessageTypes([conn]).deserialize(RawMessage(conn, 0, bytes(raw)))  # bytes are accepted too
    _assert_same_obstacles(got, want)
    assert got.header.seq == 7  # type: ignore[attr-defined]


ROCK_IDL = """module rock_msgs {
  module msg {
    struct Rock {
      double volume_m3;
      string name;
    };
  };
};
"""


@pytest.mark.parametrize("text", [ROCK_IDL, f"{SEP}IDL: rock_msgs/msg/Rock\n{ROCK_IDL}"])
def test_idl_definitions_decode(text: str) -> None:
    writer = get_typestore(Stores.ROS2_HUMBLE)
    writer.register(get_types_from_msg("float64 volume_m3\nstring name\n", "rock_msgs/msg/Rock"))
    raw = writer.serialize_cdr(
        writer.types["rock_msgs/msg/Rock"](volume_m3=0.5, name="boulder"), "rock_msgs/msg/Rock"
    )
    conn = Connection(1, "/rock", "rock_msgs/msg/Rock", "cdr", text, "ros2idl")
    got: Any = MessageTypes([conn]).deserialize(RawMessage(conn, 0, raw))
    assert (got.volume_m3, got.name) == (0.5, "boulder")


def _string_message(store: Typestore, text: str) -> memoryview:
    return store.serialize_cdr(store.types["std_msgs/msg/String"](data=text), "std_msgs/msg/String")


def test_service_event_schema_is_undecodable_but_the_rest_of_the_bag_decodes(humble: Typestore) -> None:
    service = Connection(
        1, "/add_two_ints/_service_event", "example_interfaces/srv/AddTwoInts_Event", "cdr",
        "int64 a\nint64 b\n---\nint64 sum\n", "ros2msg",
    )  # fmt: skip
    chatter = Connection(2, "/chatter", "std_msgs/msg/String", "cdr", "string data\n", "ros2msg")
    types = MessageTypes([service, chatter])
    assert "service-event schema with '---'" in types.undecodable[1]
    assert 2 not in types.undecodable
    got: Any = types.deserialize(RawMessage(chatter, 0, _string_message(humble, "hello")))
    assert got.data == "hello"
    with pytest.raises(DecodeError, match=r"'/add_two_ints/_service_event'.*service-event"):
        types.deserialize(RawMessage(service, 0, b"\x00\x01\x00\x00"))


def test_empty_definition_of_an_unknown_type_is_recorded_per_connection() -> None:
    status = Connection(
        0, "/led_array_status", "led_array_msgs/msg/Status", "ros1", "", "ros1msg", "53a14e6c"
    )
    types = MessageTypes([status])
    assert "empty message definition" in types.undecodable[0]
    assert not types.is_decodable(status)


def test_empty_definition_of_a_standard_type_uses_the_default_store(humble: Typestore) -> None:
    conn = Connection(4, "/chatter", "std_msgs/msg/String", "cdr")
    got: Any = MessageTypes([conn]).deserialize(RawMessage(conn, 0, _string_message(humble, "hi")))
    assert got.data == "hi"


def test_ros1_empty_definition_whose_md5_disagrees_with_the_default_is_undecodable() -> None:
    conn = Connection(0, "/chatter", "std_msgs/msg/String", "ros1", "", "", digest="0" * 32)
    types = MessageTypes([conn])
    assert "md5" in types.undecodable[0]


def test_definition_referring_to_an_undefined_type_is_type_not_found() -> None:
    conn = Connection(5, "/rocks", "rock_msgs/msg/Pile", "cdr", "rock_msgs/Missing[] rocks\n", "ros2msg")
    types = MessageTypes([conn])
    assert "type not found" in types.undecodable[5]
    assert "rock_msgs/msg/Missing" in types.undecodable[5]


def test_unparsable_definition_is_recorded_per_connection() -> None:
    bad = Connection(6, "/bad", "rock_msgs/msg/Bad", "cdr", "float64 1x !!\n", "ros2msg")
    good = Connection(7, "/good", "std_msgs/msg/String", "cdr")
    types = MessageTypes([bad, good])
    assert "cannot parse ros2msg definition" in types.undecodable[6]
    assert types.is_decodable(good)


def test_unsupported_payload_encoding_is_undecodable() -> None:
    conn = Connection(8, "/json", "std_msgs/msg/String", "json")
    assert "unsupported payload encoding 'json'" in MessageTypes([conn]).undecodable[8]


def test_two_connections_with_different_definitions_of_one_type_each_decode_their_own() -> None:
    v1 = Connection(1, "/rock_v1", "rock_msgs/msg/Rock", "cdr", "float64 volume_m3\n", "ros2msg")
    v2 = Connection(2, "/rock_v2", "rock_msgs/msg/Rock", "cdr", "float64 volume_m3\nstring name\n", "ros2msg")
    w1, w2 = get_typestore(Stores.ROS2_HUMBLE), get_typestore(Stores.ROS2_HUMBLE)
    w1.register(get_types_from_msg(v1.msgdef, v1.msgtype))
    w2.register(get_types_from_msg(v2.msgdef, v2.msgtype))
    raw1 = w1.serialize_cdr(w1.types[v1.msgtype](volume_m3=1.5), v1.msgtype)
    raw2 = w2.serialize_cdr(w2.types[v2.msgtype](volume_m3=2.5, name="b"), v2.msgtype)
    types = MessageTypes([v1, v2])
    assert types.undecodable == {}
    got1: Any = types.deserialize(RawMessage(v1, 0, raw1))
    got2: Any = types.deserialize(RawMessage(v2, 0, raw2))
    assert got1.volume_m3 == 1.5
    assert (got2.volume_m3, got2.name) == (2.5, "b")


def test_embedded_definition_wins_over_the_default_store() -> None:
    text = "float32 x\nfloat32 y\nfloat32 z\n"  # a writer whose Vector3 is not the default's
    conn = Connection(1, "/v", "geometry_msgs/msg/Vector3", "cdr", text, "ros2msg")
    writer = get_typestore(Stores.EMPTY)
    writer.register(get_types_from_msg(text, conn.msgtype))
    raw = writer.serialize_cdr(writer.types[conn.msgtype](x=1.0, y=2.0, z=3.0), conn.msgtype)
    got: Any = MessageTypes([conn]).deserialize(RawMessage(conn, 0, raw))
    assert (got.x, got.y, got.z) == (1.0, 2.0, 3.0)


def test_a_connection_seen_first_in_a_message_is_added_on_the_fly(humble: Typestore) -> None:
    types = MessageTypes()
    late = Connection(9, "/late", "std_msgs/msg/String", "cdr", "string data\n", "ros2msg")
    got: Any = types.deserialize(RawMessage(late, 0, _string_message(humble, "late")))
    assert got.data == "late"
    conflicting = Connection(10, "/other", "std_msgs/msg/String", "cdr", "int32 data\n", "ros2msg")
    writer = get_typestore(Stores.EMPTY)
    writer.register(get_types_from_msg(conflicting.msgdef, conflicting.msgtype))
    raw = writer.serialize_cdr(writer.types[conflicting.msgtype](data=42), conflicting.msgtype)
    assert types.deserialize(RawMessage(conflicting, 0, raw)).data == 42  # type: ignore[attr-defined]


def test_truncated_payload_is_a_decode_error_naming_the_topic(humble: Typestore) -> None:
    conn = Connection(1, "/chatter", "std_msgs/msg/String", "cdr")
    raw = _string_message(humble, "a longer text")
    with pytest.raises(DecodeError, match=r"topic '/chatter' \(std_msgs/msg/String\): cannot deserialise"):
        MessageTypes([conn]).deserialize(RawMessage(conn, 5, raw[:10]))


def test_ros1_style_type_names_are_normalised() -> None:
    assert normalize_msgtype("geometry_msgs/WrenchStamped") == "geometry_msgs/msg/WrenchStamped"
    assert normalize_msgtype("tf2_msgs/msg/TFMessage") == "tf2_msgs/msg/TFMessage"


# -- real bags ----------------------------------------------------------------------------------


@pytest.mark.realbags
def test_real_bag_with_service_events_keeps_its_topics_decodable(
    realbag: Callable[[str], Path], read_raw: Callable[..., Any]
) -> None:
    path = realbag("ros2-rosbag2-fixtures/rosbag2_tests/resources/mcap/bag_with_topics_and_service_events")
    conns, messages = read_raw(path)
    types = MessageTypes(conns)
    services = {c.id for c in conns if c.topic.endswith("/_service_event")}
    assert services
    assert services <= set(types.undecodable)
    assert all("---" in types.undecodable[i] for i in services)
    decoded = [types.deserialize(m) for m in messages if m.connection.id not in services]
    assert len(decoded) == 2  # /test_topic1 and /test_topic2 (test_msgs/Strings, defined in the bag)


@pytest.mark.realbags
def test_real_bag_with_empty_definition_reports_that_connection(
    realbag: Callable[[str], Path], read_raw: Callable[..., Any]
) -> None:
    conns, _ = read_raw(realbag("ros1-webviz-fixtures/bag-with-empty-message-definition.bag"))
    types = MessageTypes(conns)
    assert [c.msgtype for c in conns] == ["led_array_msgs/msg/Status"]
    assert "empty message definition" in types.undecodable[conns[0].id]


@pytest.mark.realbags
@pytest.mark.parametrize(
    "relative",
    [
        "ros1-pnpush-netft/ft_test.bag",
        "ros1-rosbagjs-fixtures/example.bag",
        "ros2-evo-nav2-mcap/nav2_turtlebot.mcap",
    ],
)
def test_every_message_of_real_bags_with_custom_types_deserialises(
    relative: str, realbag: Callable[[str], Path], read_raw: Callable[..., Any]
) -> None:
    conns, messages = read_raw(realbag(relative))
    types = MessageTypes(conns)
    assert types.undecodable == {}
    assert sum(1 for m in messages if types.deserialize(m) is not None) == sum(
        c.n_announced or 0 for c in conns
    )


@pytest.mark.parametrize(("encoding", "base"), [("cdr", Stores.ROS2_HUMBLE), ("ros1", Stores.ROS1_NOETIC)])
@pytest.mark.parametrize("msgtype", ["geometry_msgs/msg/WrenchStamped", "geometry_msgs/msg/PoseStamped",
                                     "sensor_msgs/msg/PointCloud2"])
def test_written_out_layouts_of_the_fast_path_types_are_the_default_stores(
    encoding: str, base: Stores, msgtype: str
) -> None:
    from workbench.decode.message_types import _stamped_layouts, layout_of

    assert _stamped_layouts()[(encoding, msgtype)] == layout_of(get_typestore(base), msgtype)


def _wrench_connection(cid: int, ros1: bool = False) -> Connection:
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    msgtype = "geometry_msgs/msg/WrenchStamped"
    text = store.generate_msgdef(msgtype, ros_version=1 if ros1 else 2)[0]
    return Connection(cid, f"/wrench{cid}", msgtype, "ros1" if ros1 else "cdr", text,
                      "ros1msg" if ros1 else "ros2msg")


@pytest.mark.parametrize("ros1", [False, True])
def test_complete_embedded_definitions_decode_and_keep_the_fast_path(ros1: bool) -> None:
    writer = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    conn = _wrench_connection(1, ros1)
    t = writer.types
    hdr: dict[str, Any] = {"stamp": t["builtin_interfaces/msg/Time"](sec=3, nanosec=4), "frame_id": "ft"}
    if ros1:
        hdr["seq"] = 0
    vec = t["geometry_msgs/msg/Vector3"]
    msg = t[conn.msgtype](header=t["std_msgs/msg/Header"](**hdr),
                          wrench=t["geometry_msgs/msg/Wrench"](force=vec(x=1.0, y=2.0, z=3.0),
                                                               torque=vec(x=4.0, y=5.0, z=6.0)))
    raw = writer.serialize_ros1(msg, conn.msgtype) if ros1 else writer.serialize_cdr(msg, conn.msgtype)
    types = MessageTypes([conn])
    got: Any = types.deserialize(RawMessage(conn, 0, bytes(raw)))
    assert (got.header.stamp.sec, got.wrench.force.z, got.wrench.torque.x) == (3, 3.0, 4.0)
    assert types.has_layout(conn, conn.msgtype)


def test_a_late_connection_without_a_definition_still_gets_the_default_types(humble: Typestore) -> None:
    wrench = _wrench_connection(1)
    types = MessageTypes([wrench])  # complete definitions: no default store needed yet
    late = Connection(2, "/chatter", "std_msgs/msg/String", "cdr")
    got: Any = types.deserialize(RawMessage(late, 0, _string_message(humble, "late")))
    assert got.data == "late"
    assert types.is_decodable(wrench)
    assert types.has_layout(wrench, wrench.msgtype)
