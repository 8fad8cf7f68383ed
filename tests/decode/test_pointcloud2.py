"""PointCloud2 decoding: every layout a driver may write gives the points a per-point reader gives."""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rosbags.typesys.store import Typestore

from workbench.core.errors import DecodeError
from workbench.decode import (
    MessageTypes,
    PointCloud,
    PointFieldSpec,
    decode_pointcloud2,
    pointcloud_from_buffer,
    pointcloud_from_ros,
)
from workbench.io.types import Connection, RawMessage

STRUCT_CODES = {1: "b", 2: "B", 3: "h", 4: "H", 5: "i", 6: "I", 7: "f", 8: "d"}
SIZES = {1: 1, 2: 1, 3: 2, 4: 2, 5: 4, 6: 4, 7: 4, 8: 8}


# -- a slow, obviously correct reference --------------------------------------------------------


@dataclass
class Reference:
    xyz: list[tuple[float, float, float]]
    n_points: int
    intensity: list[float] | None
    rgb: list[tuple[int, int, int]] | None
    extras: dict[str, list[tuple[float | int, ...]]]


def _float32(value: float) -> float:
    with np.errstate(over="ignore"):
        return float(np.float32(value))


def reference_decode(
    fields: list[PointFieldSpec],
    data: bytes,
    width: int,
    height: int,
    point_step: int,
    row_step: int,
    bigendian: bool,
) -> Reference:
    """Decode point by point with struct.unpack_from (first element of each field)."""
    order = ">" if bigendian else "<"
    by_name = {f.name: f for f in fields}

    def read(f: PointFieldSpec, base: int) -> tuple[float | int, ...]:
        count = max(f.count, 1)
        return struct.unpack_from(order + STRUCT_CODES[f.datatype] * count, data, base + f.offset)

    xyz, intensity, rgb = [], [], []
    extras: dict[str, list[tuple[float | int, ...]]] = {}
    packed = next(
        (by_name[c] for c in ("rgb", "rgba") if c in by_name and SIZES[by_name[c].datatype] == 4), None
    )
    channels = all(c in by_name and by_name[c].datatype == 2 for c in "rgb")
    used = {"x", "y", "z", "intensity"}
    if packed is not None:
        used |= {"rgb", "rgba"} & set(by_name)
    elif channels:
        used |= {"r", "g", "b", "rgb"}  # a non-packable field named "rgb" is shadowed by the channels
    for row in range(height):
        for col in range(width):
            base = row * row_step + col * point_step
            p = tuple(_float32(read(by_name[c], base)[0]) for c in "xyz")
            if not all(math.isfinite(v) for v in p):
                continue
            xyz.append(p)  # type: ignore[arg-type]
            if "intensity" in by_name:
                intensity.append(_float32(read(by_name["intensity"], base)[0]))
            if packed is not None:
                (bits,) = struct.unpack_from(order + "I", data, base + packed.offset)
                rgb.append(((bits >> 16) & 255, (bits >> 8) & 255, bits & 255))
            elif channels:
                rgb.append(tuple(read(by_name[c], base)[0] for c in "rgb"))  # type: ignore[arg-type]
            for f in fields:
                if f.name not in used:
                    extras.setdefault(f.name, []).append(read(f, base))
    return Reference(
        xyz,
        width * height,
        intensity if "intensity" in by_name else None,
        rgb if (packed is not None or channels) else None,
        extras,
    )


# -- random layouts -----------------------------------------------------------------------------

OPTIONAL = ["intensity", "rgb", "ring", "t", "r", "g", "b", "normal_x"]


@st.composite
def layouts(draw: st.DrawFn) -> tuple[list[PointFieldSpec], bytes, int, int, int, int, bool]:
    names = ["x", "y", "z", *draw(st.lists(st.sampled_from(OPTIONAL), unique=True, max_size=5))]
    names = draw(st.permutations(names))
    fields, offset = [], 0
    for name in names:
        datatype = draw(st.integers(1, 8))
        if name in "rgb" and draw(st.booleans()):
            datatype = 2  # make separate UINT8 colour channels likely
        if name == "rgb" and draw(st.booleans()):
            datatype = draw(st.sampled_from([6, 7]))  # packed colour
        count = draw(st.integers(1, 3)) if draw(st.integers(0, 4)) == 0 else 1
        offset += draw(st.integers(0, 3))  # a gap before the field, alignment not guaranteed
        fields.append(PointFieldSpec(name, offset, datatype, count))
        offset += SIZES[datatype] * count
    point_step = offset + draw(st.integers(0, 5))
    width = draw(st.integers(0, 7))
    height = draw(st.integers(1, 4))
    row_step = width * point_step + draw(st.integers(0, 9))
    bigendian = draw(st.booleans())
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    buf = bytearray(
        rng.integers(
            0,
            256,
            size=(height - 1) * row_step + width * point_step + draw(st.integers(0, 4)),
            dtype=np.uint8,
        ).tobytes()
    )
    # Plant NaN and inf coordinates (random bytes rarely make them for float64).
    order = ">" if bigendian else "<"
    for f in fields:
        if f.name in "xyz" and f.datatype in (7, 8):
            for row in range(height):
                for col in range(width):
                    roll = rng.integers(0, 6)
                    if roll < 2:
                        value = (
                            [math.nan, math.inf, -math.inf][rng.integers(0, 3)]
                            if roll == 0
                            else float(rng.normal() * 50)
                        )
                        struct.pack_into(
                            order + STRUCT_CODES[f.datatype],
                            buf,
                            row * row_step + col * point_step + f.offset,
                            value,
                        )
    return fields, bytes(buf), width, height, point_step, row_step, bigendian


@given(layouts())
@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_any_pointcloud2_layout_decodes_like_the_per_point_reference(
    layout: tuple[list[PointFieldSpec], bytes, int, int, int, int, bool],
) -> None:
    fields, data, width, height, point_step, row_step, bigendian = layout
    ref = reference_decode(fields, data, width, height, point_step, row_step, bigendian)
    for is_dense in (True, False):  # the flag only orders the checks; it must not change the result
        cloud = pointcloud_from_buffer(
            fields,
            memoryview(data),
            width=width,
            height=height,
            point_step=point_step,
            row_step=row_step,
            is_bigendian=bigendian,
            is_dense=is_dense,
        )
        assert cloud.n_points == width * height
        _assert_like_reference(cloud, ref)


def _assert_like_reference(cloud: PointCloud, ref: Reference) -> None:
    assert cloud.n_points == ref.n_points
    assert cloud.n_valid == len(ref.xyz)
    assert cloud.xyz.dtype == np.float32
    assert cloud.xyz.shape == (len(ref.xyz), 3)
    assert cloud.xyz.flags.c_contiguous
    np.testing.assert_array_equal(cloud.xyz, np.asarray(ref.xyz, dtype=np.float32).reshape(-1, 3))
    if ref.intensity is not None:
        np.testing.assert_array_equal(cloud.fields["intensity"], np.asarray(ref.intensity, dtype=np.float32))
    if ref.rgb is not None:
        assert cloud.fields["rgb"].dtype == np.uint8
        np.testing.assert_array_equal(cloud.fields["rgb"], np.asarray(ref.rgb, dtype=np.uint8).reshape(-1, 3))
    for name, values in ref.extras.items():
        got = cloud.fields[name]
        want = np.asarray(values).reshape(len(values), -1)
        np.testing.assert_array_equal(got.reshape(len(values), -1), want)
        assert got.dtype.isnative


@st.composite
def packed_layouts(draw: st.DrawFn) -> tuple[list[PointFieldSpec], bytes, int, int, int]:
    """Native float32 x, y, z side by side (the decoder's fast paths), 16-byte points likely, NaN and
    inf in any coordinate and in the other slots, the buffer not always 4-byte aligned."""
    point_step = draw(st.sampled_from([12, 16, 16, 16, 20, 24, 32]))
    x_offset = draw(st.sampled_from(range(0, point_step - 11, 4)))
    fields = [PointFieldSpec(c, x_offset + 4 * i, 7) for i, c in enumerate("xyz")]
    if x_offset >= 4:
        fields.append(PointFieldSpec("intensity", 0, 7))
    elif point_step >= 16:
        fields.append(PointFieldSpec("intensity", 12, 7))
    n = draw(st.integers(1, 2500))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    slots = rng.normal(0, 100, (n, point_step // 4)).astype(np.float32)
    share = draw(st.sampled_from([0.0, 0.001, 0.3, 1.0]))
    bad = rng.random(slots.shape) < share
    slots[bad] = rng.choice(np.array([np.nan, np.inf, -np.inf], np.float32), int(bad.sum()))
    lead = draw(st.integers(0, 3))
    return fields, bytes(lead) + slots.tobytes(), lead, n, point_step


@given(packed_layouts(), st.booleans(), st.booleans())
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_packed_xyz_clouds_decode_like_the_reference_whatever_is_dense_says(
    layout: tuple[list[PointFieldSpec], bytes, int, int, int], is_dense: bool, extra: bool,
) -> None:
    fields, data, lead, n, point_step = layout
    body = data[lead:]
    cloud = pointcloud_from_buffer(fields, memoryview(data)[lead:], width=n, height=1, point_step=point_step,
                                   row_step=n * point_step, is_bigendian=False, is_dense=is_dense,
                                   extra_fields=extra)
    ref = reference_decode(fields, body, n, 1, point_step, n * point_step, False)
    if not extra:
        ref.intensity = None
    _assert_like_reference(cloud, ref)
    if cloud.n_valid:
        assert cloud.bounds_m is not None
        np.testing.assert_array_equal(cloud.bounds_m[0], cloud.xyz.min(axis=0))
        np.testing.assert_array_equal(cloud.bounds_m[1], cloud.xyz.max(axis=0))


# -- specific layouts ---------------------------------------------------------------------------

XYZ = [PointFieldSpec("x", 0, 7), PointFieldSpec("y", 4, 7), PointFieldSpec("z", 8, 7)]


def _pack(points: list[tuple[float, ...]], fmt: str, point_step: int) -> bytes:
    out = bytearray(point_step * len(points))
    for i, p in enumerate(points):
        struct.pack_into(fmt, out, i * point_step, *p)
    return bytes(out)


def test_organised_cloud_with_row_padding_drops_nan_points_and_counts_them() -> None:
    rows = [
        [(1.0, 2.0, 3.0), (math.nan, 0.0, 0.0), (4.0, 5.0, 6.0)],
        [(7.0, 8.0, math.inf), (9.0, 10.0, 11.0), (12.0, 13.0, 14.0)],
    ]
    row_step = 3 * 12 + 4
    data = b"".join(_pack(r, "<fff", 12) + b"\xff" * 4 for r in rows)
    cloud = pointcloud_from_buffer(
        XYZ, data, width=3, height=2, point_step=12, row_step=row_step, is_bigendian=False
    )
    assert (cloud.n_points, cloud.n_valid, cloud.width, cloud.height) == (6, 4, 3, 2)
    np.testing.assert_array_equal(cloud.xyz, [[1, 2, 3], [4, 5, 6], [9, 10, 11], [12, 13, 14]])


def test_big_endian_float64_coordinates_become_float32() -> None:
    fields = [PointFieldSpec("x", 0, 8), PointFieldSpec("y", 8, 8), PointFieldSpec("z", 16, 8)]
    data = _pack([(1.5, -2.25, 3e5)], ">ddd", 24)
    cloud = pointcloud_from_buffer(
        fields, data, width=1, height=1, point_step=24, row_step=24, is_bigendian=True
    )
    np.testing.assert_array_equal(cloud.xyz, np.array([[1.5, -2.25, 3e5]], dtype=np.float32))


def test_packed_rgb_float_is_unpacked_to_uint8_channels() -> None:
    fields = [*XYZ, PointFieldSpec("rgb", 12, 7)]
    colour = struct.unpack("<f", struct.pack("<I", 0x00FF8001))[0]
    data = _pack([(0.0, 0.0, 1.0, colour)], "<ffff", 16)
    cloud = pointcloud_from_buffer(
        fields, data, width=1, height=1, point_step=16, row_step=16, is_bigendian=False
    )
    np.testing.assert_array_equal(cloud.fields["rgb"], [[255, 128, 1]])


def test_rgba_uint32_keeps_colour_and_drops_alpha() -> None:
    fields = [*XYZ, PointFieldSpec("rgba", 12, 6)]
    data = _pack([(0.0, 0.0, 1.0, 0x7F102030)], "<fffI", 16)
    cloud = pointcloud_from_buffer(
        fields, data, width=1, height=1, point_step=16, row_step=16, is_bigendian=False
    )
    np.testing.assert_array_equal(cloud.fields["rgb"], [[0x10, 0x20, 0x30]])


def test_extra_fields_keep_their_type_and_count() -> None:
    fields = [*XYZ, PointFieldSpec("ring", 12, 4), PointFieldSpec("normal", 16, 7, count=3)]
    data = _pack([(1.0, 2.0, 3.0, 7, 0, 0.1, 0.2, 0.3)], "<fffHHfff", 28)
    cloud = pointcloud_from_buffer(
        fields, data, width=1, height=1, point_step=28, row_step=28, is_bigendian=False
    )
    assert cloud.fields["ring"].dtype == np.uint16
    assert cloud.fields["ring"].tolist() == [7]
    assert cloud.fields["normal"].shape == (1, 3)
    without = pointcloud_from_buffer(
        fields, data, width=1, height=1, point_step=28, row_step=28, is_bigendian=False, extra_fields=False
    )
    assert without.fields == {}


def test_decoded_arrays_do_not_alias_the_message_buffer() -> None:
    fields = [*XYZ, PointFieldSpec("intensity", 12, 7)]
    buf = bytearray(_pack([(1.0, 2.0, 3.0, 4.0)], "<ffff", 16))
    cloud = pointcloud_from_buffer(
        fields, memoryview(buf), width=1, height=1, point_step=16, row_step=16, is_bigendian=False
    )
    buf[:] = b"\x00" * 16
    assert cloud.xyz.tolist() == [[1.0, 2.0, 3.0]]
    assert cloud.fields["intensity"].tolist() == [4.0]


def test_empty_cloud_has_no_points() -> None:
    cloud = pointcloud_from_buffer(XYZ, b"", width=0, height=1, point_step=12, row_step=0, is_bigendian=False)
    assert cloud.xyz.shape == (0, 3)
    assert cloud.n_points == 0


def test_data_shorter_than_declared_is_a_decode_error() -> None:
    with pytest.raises(DecodeError, match=r"data holds 20 bytes.*need 24"):
        pointcloud_from_buffer(
            XYZ, b"\x00" * 20, width=2, height=1, point_step=12, row_step=24, is_bigendian=False
        )


def test_missing_z_field_is_a_decode_error() -> None:
    with pytest.raises(DecodeError, match="no z field"):
        pointcloud_from_buffer(
            XYZ[:2], b"\x00" * 8, width=1, height=1, point_step=8, row_step=8, is_bigendian=False
        )


def test_coordinate_beyond_point_step_is_a_decode_error() -> None:
    with pytest.raises(DecodeError, match="does not fit in point_step 10"):
        pointcloud_from_buffer(
            XYZ, b"\x00" * 12, width=1, height=1, point_step=10, row_step=10, is_bigendian=False
        )


def test_row_step_smaller_than_a_row_is_a_decode_error() -> None:
    with pytest.raises(DecodeError, match="row_step 12 is smaller"):
        pointcloud_from_buffer(
            XYZ, b"\x00" * 48, width=2, height=2, point_step=12, row_step=12, is_bigendian=False
        )


# -- through the message path -------------------------------------------------------------------


def _ros_cloud(store: Typestore, points: np.ndarray, frame_id: str = "lidar", sec: int = 3) -> object:
    t = store.types
    data = points.astype("<f4").view(np.uint8).reshape(-1)
    fields = [
        t["sensor_msgs/msg/PointField"](name=c, offset=4 * i, datatype=7, count=1)
        for i, c in enumerate("xyz")
    ]
    header = t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=5), frame_id=frame_id
    )
    return t["sensor_msgs/msg/PointCloud2"](
        header=header,
        height=1,
        width=len(points),
        fields=fields,
        is_bigendian=False,
        point_step=12,
        row_step=12 * len(points),
        data=data,
        is_dense=True,
    )


@pytest.mark.parametrize("little_endian", [True, False])
def test_raw_cdr_cloud_decodes_with_header(humble: Typestore, little_endian: bool) -> None:
    points = np.arange(30, dtype=np.float32).reshape(10, 3)
    raw = humble.serialize_cdr(
        _ros_cloud(humble, points), "sensor_msgs/msg/PointCloud2", little_endian=little_endian
    )
    conn = Connection(1, "/points", "sensor_msgs/msg/PointCloud2", "cdr")
    cloud = decode_pointcloud2(RawMessage(conn, 99, raw), MessageTypes([conn]))
    np.testing.assert_array_equal(cloud.xyz, points)
    assert (cloud.header_stamp_ns, cloud.frame_id) == (3_000_000_005, "lidar")


def test_raw_cloud_with_broken_layout_names_the_topic(humble: Typestore) -> None:
    msg = _ros_cloud(humble, np.zeros((2, 3), dtype=np.float32))
    msg.data = msg.data[:20]  # type: ignore[attr-defined]
    raw = humble.serialize_cdr(msg, "sensor_msgs/msg/PointCloud2")
    conn = Connection(1, "/velodyne_points", "sensor_msgs/msg/PointCloud2", "cdr")
    with pytest.raises(DecodeError, match=r"'/velodyne_points'.*data holds 20 bytes"):
        decode_pointcloud2(RawMessage(conn, 0, raw), MessageTypes([conn]))


def test_decoding_another_type_as_a_cloud_is_a_decode_error() -> None:
    conn = Connection(1, "/ft", "geometry_msgs/msg/WrenchStamped", "cdr")
    with pytest.raises(DecodeError, match="expected sensor_msgs/msg/PointCloud2"):
        decode_pointcloud2(RawMessage(conn, 0, b"\x00\x01\x00\x00"), MessageTypes([conn]))


# -- real bags ----------------------------------------------------------------------------------

REAL_CLOUDS = [
    ("ros1-cdcpd-rope/rope_example_11_points_2020-02-26-10-26-45.bag", 3),
    ("ros1-cdcpd-rope/rope_example_2020-02-20-16-58-46.bag", 7),
    ("ros1-ros_numpy/test.bag", 1),
    ("ros2-truck-icp-mcap/outlier.mcap", 3),
    ("synthetic-rosbags-rs/test_bag_mcap", 2),
    ("synthetic-rosbags-rs/test_bag_sqlite3", 2),
]


@pytest.mark.realbags
@pytest.mark.parametrize(("relative", "n_messages"), REAL_CLOUDS)
def test_every_real_pointcloud2_decodes_like_the_reference(
    relative: str, n_messages: int, realbag: Callable[[str], Path], read_raw: Callable[..., Any]
) -> None:
    conns, messages = read_raw(realbag(relative), "sensor_msgs/msg/PointCloud2")
    types = MessageTypes(conns)
    n = 0
    for msg in messages:
        cloud = decode_pointcloud2(msg, types)
        ros = types.deserialize(msg)
        fields = [PointFieldSpec(f.name, f.offset, f.datatype, f.count) for f in ros.fields]  # type: ignore[attr-defined]
        ref = reference_decode(
            fields,
            bytes(ros.data),
            ros.width,
            ros.height,  # type: ignore[attr-defined]
            ros.point_step,
            ros.row_step,
            ros.is_bigendian,
        )  # type: ignore[attr-defined]
        assert cloud.n_points == ref.n_points
        np.testing.assert_array_equal(cloud.xyz, np.asarray(ref.xyz, dtype=np.float32).reshape(-1, 3))
        np.testing.assert_array_equal(cloud.xyz, pointcloud_from_ros(ros).xyz)
        n += 1
    assert n == n_messages


@pytest.mark.realbags
def test_ros_numpy_cloud_with_separate_colour_bytes_and_point_step_15_gives_rgb(
    realbag: Callable[[str], Path], read_raw: Callable[..., Any]
) -> None:
    conns, messages = read_raw(realbag("ros1-ros_numpy/test.bag"), "sensor_msgs/msg/PointCloud2")
    types = MessageTypes(conns)
    (msg,) = list(messages)
    cloud = decode_pointcloud2(msg, types)
    ros = types.deserialize(msg)
    assert ros.point_step == 15  # type: ignore[attr-defined]
    data = np.frombuffer(bytes(ros.data), dtype=np.uint8).reshape(-1, 15)  # type: ignore[attr-defined]
    assert cloud.fields["rgb"].shape == (100, 3)
    np.testing.assert_array_equal(cloud.fields["rgb"], data[:, 12:15])
    assert set(cloud.fields) == {"rgb"}


@pytest.mark.realbags
def test_truck_mcap_clouds_decode_in_full(
    realbag: Callable[[str], Path], read_raw: Callable[..., Any]
) -> None:
    conns, messages = read_raw(realbag("ros2-truck-icp-mcap/outlier.mcap"), "sensor_msgs/msg/PointCloud2")
    types = MessageTypes(conns)
    clouds = [decode_pointcloud2(m, types) for m in messages]
    assert sorted(c.n_points for c in clouds) == [35200, 80256, 80256]
    assert all(c.xyz.shape == (c.n_valid, 3) and c.n_valid > 0 for c in clouds)


@pytest.mark.parametrize("n", [1, 5, 63, 64, 65, 1000, 4097])
def test_bounds_equal_numpys_min_and_max_and_show_non_finite_points(n: int) -> None:
    from workbench.decode import xyz_bounds

    pts = np.random.default_rng(n).normal(0, 3, (n, 3)).astype(np.float32)
    lo, hi = xyz_bounds(pts)
    np.testing.assert_array_equal(lo, pts.min(axis=0))
    np.testing.assert_array_equal(hi, pts.max(axis=0))
    pts[n // 2, 1] = np.nan
    assert not np.isfinite(xyz_bounds(pts)[0]).all()


def test_the_fast_path_reports_the_bounds_of_the_valid_points_only() -> None:
    pts = np.random.default_rng(0).normal(0, 1, (500, 4)).astype(np.float32)
    pts[::7, 0] = np.nan
    pts[3, 2] = np.inf
    fields = [PointFieldSpec(n, 4 * i, 7) for i, n in enumerate(("x", "y", "z", "intensity"))]
    for extra in (False, True):
        data = memoryview(pts.view(np.uint8).reshape(-1))
        cloud = pointcloud_from_buffer(fields, data, width=500, height=1, point_step=16, row_step=16 * 500,
                                       is_bigendian=False, extra_fields=extra)
        assert cloud.bounds_m is not None
        np.testing.assert_array_equal(cloud.bounds_m[0], cloud.xyz.min(axis=0))
        np.testing.assert_array_equal(cloud.bounds_m[1], cloud.xyz.max(axis=0))
        assert cloud.n_valid == 500 - len(range(0, 500, 7)) - (3 % 7 != 0)
