"""WrenchStamped: the direct wire reader gives exactly what rosbags' generic deserialiser gives."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from workbench.core.errors import DecodeError
from workbench.decode import MessageTypes, Wrench, decode_wrench, wrench_from_ros
from workbench.io.types import Connection, RawMessage

WRENCH = "geometry_msgs/msg/WrenchStamped"
CDR_CONN = Connection(1, "/ft_sensor/wrench", WRENCH, "cdr")
ROS1_CONN = Connection(2, "/netft_data", WRENCH, "ros1")

values = st.floats(allow_nan=False, width=64)
frame_ids = st.text(max_size=12)  # byte lengths 0..48 after UTF-8: every CDR alignment case


def _wrench(
    store: Typestore, sec: int, nanosec: int, frame_id: str, v: tuple[float, ...], **extra: Any
) -> Any:
    t = store.types
    header: dict[str, Any] = {
        "stamp": t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
        "frame_id": frame_id,
    }
    if "seq" in [f[0] for f in store.fielddefs["std_msgs/msg/Header"][1]]:
        header["seq"] = 12345
    vec = t["geometry_msgs/msg/Vector3"]
    return t[WRENCH](
        header=t["std_msgs/msg/Header"](**header),
        wrench=t["geometry_msgs/msg/Wrench"](
            force=vec(x=v[0], y=v[1], z=v[2]), torque=vec(x=v[3], y=v[4], z=v[5])
        ),
        **extra,
    )


class _NoGeneric(MessageTypes):
    """MessageTypes whose generic deserialiser must not be reached (proves the fast path ran)."""

    def deserialize(self, msg: RawMessage) -> object:
        raise AssertionError("generic deserialiser used")


def _expected(sec: int, nanosec: int, frame_id: str, v: tuple[float, ...]) -> Wrench:
    return Wrench(sec * 1_000_000_000 + nanosec, frame_id, v[:3], v[3:])


@given(
    sec=st.integers(-(2**31), 2**31 - 1),
    nanosec=st.integers(0, 999_999_999),
    frame_id=frame_ids,
    v=st.tuples(*[values] * 6),
    little_endian=st.booleans(),
)
@settings(max_examples=200, deadline=None)
def test_cdr_fast_path_matches_rosbags_serializer(
    humble: Typestore, sec: int, nanosec: int, frame_id: str, v: tuple[float, ...], little_endian: bool
) -> None:
    raw = humble.serialize_cdr(
        _wrench(humble, sec, nanosec, frame_id, v), WRENCH, little_endian=little_endian
    )
    msg = RawMessage(CDR_CONN, 0, raw)
    fast = decode_wrench(msg, _NoGeneric([CDR_CONN]))
    assert fast == _expected(sec, nanosec, frame_id, v)
    assert fast == wrench_from_ros(MessageTypes([CDR_CONN]).deserialize(msg))


@given(
    sec=st.integers(0, 2**31 - 1),
    nanosec=st.integers(0, 999_999_999),
    frame_id=frame_ids,
    v=st.tuples(*[values] * 6),
)
@settings(max_examples=200, deadline=None)
def test_ros1_fast_path_matches_rosbags_serializer(
    noetic: Typestore, sec: int, nanosec: int, frame_id: str, v: tuple[float, ...]
) -> None:
    raw = noetic.serialize_ros1(_wrench(noetic, sec, nanosec, frame_id, v), WRENCH)
    msg = RawMessage(ROS1_CONN, 0, raw)
    assert decode_wrench(msg, _NoGeneric([ROS1_CONN])) == _expected(sec, nanosec, frame_id, v)
    assert decode_wrench(msg, _NoGeneric([ROS1_CONN])) == wrench_from_ros(
        MessageTypes([ROS1_CONN]).deserialize(msg)
    )


@pytest.mark.parametrize("length", range(13))
@pytest.mark.parametrize("little_endian", [True, False])
def test_cdr_fast_path_handles_every_frame_id_alignment(
    humble: Typestore, length: int, little_endian: bool
) -> None:
    frame_id = "abcdefghijkl"[:length]
    v = (1.0, -2.0, 3.5, math.pi, -math.e, 1e-300)
    raw = humble.serialize_cdr(_wrench(humble, 7, 8, frame_id, v), WRENCH, little_endian=little_endian)
    assert decode_wrench(RawMessage(CDR_CONN, 0, raw), _NoGeneric([CDR_CONN])) == _expected(7, 8, frame_id, v)


@pytest.mark.parametrize("length", range(13))
def test_ros1_fast_path_handles_every_frame_id_length(noetic: Typestore, length: int) -> None:
    frame_id = "abcdefghijkl"[:length]
    v = (1.0, -2.0, 3.5, math.pi, -math.e, 1e-300)
    raw = noetic.serialize_ros1(_wrench(noetic, 7, 8, frame_id, v), WRENCH)
    assert decode_wrench(RawMessage(ROS1_CONN, 0, raw), _NoGeneric([ROS1_CONN])) == _expected(
        7, 8, frame_id, v
    )


def test_non_standard_wrench_definition_falls_back_to_the_generic_deserialiser() -> None:
    text = "std_msgs/Header header\ngeometry_msgs/Wrench wrench\nfloat64 temperature_c\n"
    writer = get_typestore(Stores.ROS2_HUMBLE)
    del writer.fielddefs[WRENCH], writer.types[WRENCH]
    writer.register(get_types_from_msg(text, WRENCH))
    msg = _wrench(writer, 1, 2, "ft", (1.0, 2.0, 3.0, 4.0, 5.0, 6.0), temperature_c=35.0)
    conn = Connection(3, "/ft", WRENCH, "cdr", text, "ros2msg")
    types = MessageTypes([conn])
    assert not types.has_layout(conn, WRENCH)
    got = decode_wrench(RawMessage(conn, 0, writer.serialize_cdr(msg, WRENCH)), types)
    assert got == Wrench(1_000_000_002, "ft", (1.0, 2.0, 3.0), (4.0, 5.0, 6.0))


def test_truncated_wrench_is_a_decode_error_naming_the_topic(humble: Typestore) -> None:
    raw = humble.serialize_cdr(_wrench(humble, 1, 2, "ft", (0.0,) * 6), WRENCH)
    with pytest.raises(DecodeError, match="'/ft_sensor/wrench'"):
        decode_wrench(RawMessage(CDR_CONN, 0, raw[:-8]), MessageTypes([CDR_CONN]))


def test_another_type_is_not_decoded_as_a_wrench() -> None:
    conn = Connection(4, "/pose", "geometry_msgs/msg/PoseStamped", "cdr")
    with pytest.raises(DecodeError, match="expected geometry_msgs/msg/WrenchStamped"):
        decode_wrench(RawMessage(conn, 0, b""), MessageTypes([conn]))


@pytest.mark.realbags
def test_real_netft_wrenches_fast_path_equals_generic_on_every_message(
    realbag: Callable[[str], Path], read_raw: Callable[..., Any]
) -> None:
    conns, messages = read_raw(realbag("ros1-pnpush-netft/ft_test.bag"), WRENCH)
    types = MessageTypes(conns)
    fast_only = _NoGeneric(conns)
    n = 0
    for msg in messages:
        assert decode_wrench(msg, fast_only) == wrench_from_ros(types.deserialize(msg))
        n += 1
    assert n == 1340


@pytest.mark.realbags
@pytest.mark.parametrize(
    "relative", ["synthetic-rosbags-rs/test_bag_mcap", "synthetic-rosbags-rs/test_bag_sqlite3"]
)
def test_synthetic_ros2_wrenches_decode_by_the_fast_path(
    relative: str, realbag: Callable[[str], Path], read_raw: Callable[..., Any]
) -> None:
    conns, messages = read_raw(realbag(relative), WRENCH)
    types = MessageTypes(conns)
    msgs = list(messages)
    assert len(msgs) == 2
    for msg in msgs:
        assert decode_wrench(msg, _NoGeneric(conns)) == wrench_from_ros(types.deserialize(msg))


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
def test_batch_decoding_equals_one_by_one_for_mixed_frame_ids_and_stamps(encoding: str) -> None:
    from rosbags.typesys import Stores, get_typestore

    from workbench.decode import decode_wrench_batch
    from workbench.decode.wire import parse_stamped_doubles

    ts = get_typestore(Stores.ROS2_HUMBLE if encoding == "cdr" else Stores.ROS1_NOETIC)
    t = ts.types
    rng = np.random.default_rng(4)
    payloads = []
    for i in range(60):
        frame = ["ft", "ft_sensor_link", "", "a"][i % 4] if i % 3 else "ft"
        stamp = t["builtin_interfaces/msg/Time"](sec=int(rng.integers(0, 2**31 - 1)),
                                                 nanosec=int(rng.integers(0, 10**9)))
        hdr = (t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame) if encoding == "cdr"
               else t["std_msgs/msg/Header"](seq=i, stamp=stamp, frame_id=frame))
        v = rng.normal(0, 10, 6)
        v3 = t["geometry_msgs/msg/Vector3"]
        msg = t["geometry_msgs/msg/WrenchStamped"](header=hdr, wrench=t["geometry_msgs/msg/Wrench"](
            force=v3(x=v[0], y=v[1], z=v[2]), torque=v3(x=v[3], y=v[4], z=v[5])))
        ser = ts.serialize_cdr if encoding == "cdr" else ts.serialize_ros1
        payloads.append(bytes(ser(msg, "geometry_msgs/msg/WrenchStamped")))
    batch = decode_wrench_batch(payloads, encoding)
    assert batch is not None
    for i, p in enumerate(payloads):
        stamp, frame, values = parse_stamped_doubles(p, encoding, 6)  # type: ignore[misc]
        assert batch.header_stamp_ns[i] == stamp
        assert batch.frame_id[i] == frame
        assert tuple(batch.values[i]) == values


def test_batch_decoding_declines_payloads_that_do_not_fit() -> None:
    from workbench.decode import decode_wrench_batch

    assert decode_wrench_batch([b"\x00\x01" + b"\x00" * 30], "cdr") is None
    assert decode_wrench_batch([b"\x00" * 10], "ros1") is None
    assert decode_wrench_batch([b"\x00" * 80], "json") is None


def test_split_batch_decodes_the_good_rows_and_sets_only_the_odd_ones_aside(humble: Typestore) -> None:
    from workbench.decode import decode_wrench_batch, split_wrench_batch

    payloads = [bytes(humble.serialize_cdr(_wrench(humble, 1, i, "ft", (i, 0, 0, 0, 0, float(i))), WRENCH))
                for i in range(10)]
    payloads[4] = payloads[4][:30]
    batch, rejected = split_wrench_batch(payloads, "cdr")
    assert rejected.tolist() == [4]
    assert batch.values[:, 0].tolist() == [0, 1, 2, 3, 5, 6, 7, 8, 9]
    assert batch.header_stamp_ns.tolist() == [1_000_000_000 + i for i in (0, 1, 2, 3, 5, 6, 7, 8, 9)]
    assert batch.frame_id == ["ft"] * 9
    assert decode_wrench_batch(payloads, "cdr") is None
    whole, none = split_wrench_batch(payloads[:4], "cdr")
    assert none.size == 0
    assert whole.values.shape == (4, 6)


def test_implausible_wrenches_are_non_finite_or_beyond_the_limits_and_raise_no_warning() -> None:
    import warnings

    from workbench.decode import implausible_wrench

    rows = np.array([
        [1.0, 2.0, 3.0, 0.1, 0.2, 0.3],
        [2.9e229, 0.0, 0.0, 0.0, 0.0, 0.0],
        [1e308, 1e308, 1e308, 1e308, 1e308, 1e308],
        [np.nan, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, -np.inf, 0.0],
        [7_000.0, 7_000.0, 1.0, 0.0, 0.0, 0.0],    # components fine, |force| 9.9 kN: fine
        [7_100.0, 7_100.0, 0.0, 0.0, 0.0, 0.0],    # |force| 10.04 kN
        [0.0, 0.0, 0.0, 0.0, 0.0, -1_000.5],
    ])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        bad = implausible_wrench(rows, 10_000.0, 1_000.0)
    assert bad.tolist() == [False, True, True, True, True, False, True, True]
