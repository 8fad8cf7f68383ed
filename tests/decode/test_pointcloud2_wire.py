"""The direct CDR reader of PointCloud2 messages decodes exactly what rosbags' deserialiser decodes,
and hands every message it does not read exactly as rosbags would to rosbags (issue 18: rosbags
generates its deserialiser at the first cloud of a process, some 15 ms of every ingest)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from workbench.core.errors import DecodeError
from workbench.decode import MessageTypes, PointCloud, decode_pointcloud2, pointcloud_from_ros
from workbench.decode.wire import parse_pointcloud2_cdr
from workbench.io.types import Connection, RawMessage

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"


def _connection(store: Typestore) -> Connection:
    """A connection with the embedded definition an MCAP writer stores (complete: no default store)."""
    text = store.generate_msgdef(POINTCLOUD2, ros_version=2)[0]
    return Connection(1, "/points", POINTCLOUD2, "cdr", text, "ros2msg")


def _cloud(store: Typestore, *, n: int = 7, height: int = 1, frame_id: str = "lidar", sec: int = 3,
           nanosec: int = 5, names: tuple[str, ...] = ("x", "y", "z", "intensity"), datatype: int = 7,
           pad: int = 0, is_bigendian: bool = False, is_dense: bool = False, seed: int = 0) -> object:
    t = store.types
    size = {1: 1, 2: 1, 3: 2, 4: 2, 5: 4, 6: 4, 7: 4, 8: 8}[datatype]
    point_step = size * len(names) + pad
    fields = [t["sensor_msgs/msg/PointField"](name=c, offset=size * i, datatype=datatype, count=1)
              for i, c in enumerate(names)]
    width = n // height if height else 0
    data = np.random.default_rng(seed).integers(0, 256, width * height * point_step, dtype=np.uint8)
    stamp = t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
    ros1 = "seq" in [name for name, _ in store.fielddefs["std_msgs/msg/Header"][1]]
    header = t["std_msgs/msg/Header"](**({"seq": 9} if ros1 else {}), stamp=stamp, frame_id=frame_id)
    return t[POINTCLOUD2](header=header, height=height, width=width, fields=fields, is_bigendian=is_bigendian,
                          point_step=point_step, row_step=width * point_step, data=data, is_dense=is_dense)


def _generic(msg: RawMessage, types: MessageTypes, extra_fields: bool = True) -> PointCloud:
    """The message path before the direct reader: rosbags, then :func:`pointcloud_from_ros`."""
    ros = types.deserialize(msg)
    try:
        return pointcloud_from_ros(ros, extra_fields=extra_fields)
    except DecodeError as err:
        conn = msg.connection
        raise DecodeError(f"topic {conn.topic!r} at {msg.log_time_ns} ns: {err}") from err


def _outcome(decode: Callable[[], PointCloud]) -> tuple[str, Any]:
    try:
        cloud = decode()
    except DecodeError as err:
        return "error", str(err)
    return "cloud", (cloud.header_stamp_ns, cloud.frame_id, cloud.width, cloud.height, cloud.n_points,
                     cloud.xyz.dtype, cloud.xyz.tobytes(), cloud.bounds_m is None or
                     tuple(b.tobytes() for b in cloud.bounds_m),
                     {k: (v.dtype, v.shape, v.tobytes()) for k, v in cloud.fields.items()})


def _same_as_rosbags(raw: bytes, conn: Connection, extra_fields: bool = True,
                     types: tuple[MessageTypes, MessageTypes] | None = None) -> tuple[str, Any]:
    """What the message path gives for ``raw``, asserted equal to what rosbags' path gives (``types``:
    the bag's message types for each path, made once for many messages)."""
    msg = RawMessage(conn, 42, memoryview(raw))
    direct_types, generic_types = types or (MessageTypes([conn]), MessageTypes([conn]))
    direct = _outcome(lambda: decode_pointcloud2(msg, direct_types, extra_fields=extra_fields))
    assert direct == _outcome(lambda: _generic(msg, generic_types, extra_fields))
    return direct


@pytest.mark.parametrize("little_endian", [True, False])
@pytest.mark.parametrize("cloud", [
    {}, {"n": 0}, {"n": 12, "height": 3}, {"frame_id": ""}, {"frame_id": "ça/ü"}, {"names": ("x", "y", "z")},
    {"names": ("x", "y", "z", "rgb")}, {"datatype": 8}, {"datatype": 2}, {"pad": 3}, {"is_bigendian": True},
    {"is_dense": True}, {"sec": -2, "nanosec": 999_999_999}, {"names": ("x", "y")}, {"names": ()},
])
def test_a_cloud_decodes_as_through_rosbags(humble: Typestore, little_endian: bool,
                                            cloud: dict[str, Any]) -> None:
    conn = _connection(humble)
    raw = bytes(humble.serialize_cdr(_cloud(humble, **cloud), POINTCLOUD2, little_endian=little_endian))
    assert parse_pointcloud2_cdr(raw) is not None
    _same_as_rosbags(raw, conn)
    _same_as_rosbags(raw, conn, extra_fields=False)


def test_the_direct_reader_reads_what_rosbags_deserialises(humble: Typestore) -> None:
    raw = bytes(humble.serialize_cdr(_cloud(humble, frame_id="base"), POINTCLOUD2))
    wire = parse_pointcloud2_cdr(raw)
    ros: Any = humble.deserialize_cdr(raw, POINTCLOUD2)
    assert wire is not None
    assert (wire.header_stamp_ns, wire.frame_id) == (3_000_000_005, "base")
    assert wire.fields == tuple((f.name, f.offset, f.datatype, f.count) for f in ros.fields)
    assert (wire.height, wire.width, wire.is_bigendian, wire.point_step, wire.row_step, wire.is_dense) == (
        ros.height, ros.width, ros.is_bigendian, ros.point_step, ros.row_step, ros.is_dense)
    assert raw[wire.data_offset:wire.data_offset + wire.data_size] == ros.data.tobytes()


@pytest.mark.parametrize("little_endian", [True, False])
def test_every_truncation_is_refused_and_decodes_or_fails_as_through_rosbags(humble: Typestore,
                                                                             little_endian: bool) -> None:
    conn = _connection(humble)
    raw = bytes(humble.serialize_cdr(_cloud(humble, n=2, names=("x", "y", "z")), POINTCLOUD2,
                                     little_endian=little_endian))
    types = (MessageTypes([conn]), MessageTypes([conn]))
    for end in range(len(raw)):
        kind, _ = _same_as_rosbags(raw[:end], conn, types=types)
        assert kind == "error" or end >= len(raw) - 3, end
    _same_as_rosbags(raw + b"\x00" * 3, conn, types=types)
    assert _same_as_rosbags(raw + b"\x00" * 4, conn, types=types)[0] == "error"  # more than CDR padding


@pytest.fixture(scope="module")
def both_types(humble: Typestore) -> tuple[MessageTypes, MessageTypes]:
    """The message types of one cloud connection, for each path (made once for many messages)."""
    conn = _connection(humble)
    return MessageTypes([conn]), MessageTypes([conn])


@settings(max_examples=300)
@given(position=st.integers(0, 200), value=st.integers(0, 255), little_endian=st.booleans())
def test_a_corrupted_byte_decodes_or_fails_as_through_rosbags(humble: Typestore, both_types: Any,
                                                              position: int, value: int,
                                                              little_endian: bool) -> None:
    conn = _connection(humble)
    types = both_types
    raw = bytearray(humble.serialize_cdr(_cloud(humble, n=3, frame_id="lidar"), POINTCLOUD2,
                                         little_endian=little_endian))
    raw[position % len(raw)] = value
    _same_as_rosbags(bytes(raw), conn, types=types)


def test_a_connection_with_another_layout_is_deserialised_by_rosbags(noetic: Typestore) -> None:
    # a ROS 1 PointCloud2 definition (its header has a seq) carried as CDR: not the standard layout
    text = noetic.generate_msgdef(POINTCLOUD2, ros_version=1)[0]
    conn = Connection(1, "/points", POINTCLOUD2, "cdr", text, "ros1msg")
    types = MessageTypes([conn])
    assert not types.has_layout(conn, POINTCLOUD2)
    raw = bytes(noetic.serialize_cdr(_cloud(noetic), POINTCLOUD2))
    _same_as_rosbags(raw, conn)


def test_a_bag_s_first_cloud_generates_no_rosbags_deserialiser(humble: Typestore) -> None:
    conn = _connection(humble)
    raw = bytes(humble.serialize_cdr(_cloud(humble), POINTCLOUD2))
    types = MessageTypes([conn])
    decode_pointcloud2(RawMessage(conn, 0, memoryview(raw)), types)
    store = types._entries[conn.id].store
    assert POINTCLOUD2 not in store.cache  # rosbags' generated (de)serialisers, by type


@pytest.mark.realbags
@pytest.mark.parametrize("relative", ["ros2-truck-icp-mcap/outlier.mcap",
                                      "synthetic-rosbags-rs/test_bag_mcap",
                                      "synthetic-rosbags-rs/test_bag_sqlite3"])
def test_real_ros2_clouds_decode_as_through_rosbags(relative: str, realbag: Callable[[str], Path],
                                                   read_raw: Callable[..., Any]) -> None:
    conns, messages = read_raw(realbag(relative), POINTCLOUD2)
    types = MessageTypes(conns)
    n = 0
    for msg in messages:
        assert types.has_layout(msg.connection, POINTCLOUD2)
        assert parse_pointcloud2_cdr(msg.data) is not None
        direct = _outcome(lambda m=msg: decode_pointcloud2(m, types))
        assert direct == _outcome(lambda m=msg: _generic(m, types))
        n += 1
    assert n > 0


def test_the_default_store_is_not_loaded_to_check_a_cloud_s_layout() -> None:
    conn = _connection(get_typestore(Stores.ROS2_HUMBLE))
    types = MessageTypes([conn])
    assert types.has_layout(conn, POINTCLOUD2)
    assert types._light == {"cdr"}  # the bag's own definitions only
