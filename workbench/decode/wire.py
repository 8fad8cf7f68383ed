"""Direct readers for fixed message layouts in CDR and ROS 1 wire format.

They skip the generic deserialiser for the hot message types (a 1 kHz wrench stream is nearly all
messages of a bag). They return ``None`` whenever the bytes do not look exactly as expected;
callers then fall back to the generic deserialiser, which produces the proper error. CDR
alignment is relative to the end of the 4-byte encapsulation header.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

__all__ = ["CloudWire", "parse_pointcloud2_cdr", "parse_stamped_doubles"]

_ROS1_HEAD = struct.Struct("<IIII")  # seq, sec, nsec, frame_id length
_CDR_HEAD = {0: struct.Struct(">iII"), 1: struct.Struct("<iII")}  # sec, nanosec, frame_id length
_DOUBLES_LE = {n: struct.Struct(f"<{n}d") for n in range(1, 9)}
_DOUBLES_BE = {n: struct.Struct(f">{n}d") for n in range(1, 9)}


def parse_stamped_doubles(
    data: memoryview | bytes, encoding: str, n: int
) -> tuple[int, str, tuple[float, ...]] | None:
    """Parse ``std_msgs/Header`` followed by ``n`` float64 (WrenchStamped: 6, PoseStamped: 7).

    Returns ``(header_stamp_ns, frame_id, values)`` or ``None`` when the bytes do not fit.
    """
    size = len(data)
    try:
        if encoding == "cdr":
            if size < 16 or data[0] != 0:
                return None
            head = _CDR_HEAD.get(data[1])
            if head is None:
                return None
            sec, nsec, slen = head.unpack_from(data, 4)
            end_str = 16 + slen
            frame_id = str(data[16 : end_str - 1], "utf-8") if slen > 0 else ""
            pos = 4 + ((12 + slen + 7) & ~7)
            values = (_DOUBLES_LE if data[1] else _DOUBLES_BE)[n].unpack_from(data, pos)
            end = pos + 8 * n
            if not end <= size <= end + 3:
                return None
        elif encoding == "ros1":
            _, sec, nsec, slen = _ROS1_HEAD.unpack_from(data, 0)
            pos = 16 + slen
            frame_id = str(data[16:pos], "utf-8")
            values = _DOUBLES_LE[n].unpack_from(data, pos)
            if pos + 8 * n != size:
                return None
        else:
            return None
    except (struct.error, UnicodeDecodeError, KeyError):
        return None
    return sec * 1_000_000_000 + nsec, frame_id, values


class CloudWire(NamedTuple):
    """The parts of a CDR ``sensor_msgs/PointCloud2`` that decoding needs, as rosbags reads them;
    the point data is ``data_size`` bytes from ``data_offset`` of the message bytes."""

    header_stamp_ns: int
    frame_id: str
    height: int
    width: int
    fields: tuple[tuple[str, int, int, int], ...]  # PointField name, offset, datatype, count
    is_bigendian: bool
    point_step: int
    row_step: int
    data_offset: int
    data_size: int
    is_dense: bool


_U32 = {0: struct.Struct(">I"), 1: struct.Struct("<I")}
_CLOUD_SIZE = {0: struct.Struct(">II"), 1: struct.Struct("<II")}  # height, width
_POINT_FIELD = {0: struct.Struct(">IB3xI"), 1: struct.Struct("<IB3xI")}  # offset, datatype, (pad,) count
_CLOUD_STEPS = {0: struct.Struct(">?3xIII"), 1: struct.Struct("<?3xIII")}  # is_bigendian, steps, data size


def _cdr_string(data: memoryview | bytes, pos: int, u32: struct.Struct) -> tuple[str, int]:
    """The CDR string at relative ``pos`` (length with its NUL, bytes, NUL) and the position after it;
    ValueError (UnicodeDecodeError) when rosbags' ``check_string`` or decoding would fail."""
    (length,) = u32.unpack_from(data, 4 + pos)
    end = 4 + pos + 4 + length
    if length < 1 or end > len(data) or data[end - 1] != 0:
        raise ValueError("bad string")
    return str(data[4 + pos + 4 : end - 1], "utf-8"), pos + 4 + length


def parse_pointcloud2_cdr(data: memoryview | bytes) -> CloudWire | None:
    """Parse a CDR ``sensor_msgs/msg/PointCloud2`` of the standard layout without rosbags'
    generated deserialiser (its generation costs some 15 ms at the first cloud of a process).

    Reads what rosbags reads, with its alignment (relative to the end of the encapsulation header)
    and its checks (string lengths and terminators, sequence counts against the bytes left, at most
    3 trailing bytes); returns ``None`` whenever any of them would fail, so that the caller's generic
    deserialiser raises the proper error.
    """
    size = len(data)
    try:
        if size < 4 or data[0] != 0 or data[1] not in (0, 1):
            return None
        little = data[1]
        u32 = _U32[little]
        sec, nsec, _ = _CDR_HEAD[little].unpack_from(data, 4)
        frame_id, pos = _cdr_string(data, 8, u32)
        pos = (pos + 3) & ~3
        height, width = _CLOUD_SIZE[little].unpack_from(data, 4 + pos)
        (n_fields,) = u32.unpack_from(data, 4 + pos + 8)
        pos += 12
        if 4 + pos + n_fields > size:
            return None
        point_field = _POINT_FIELD[little]
        fields = []
        for _ in range(n_fields):
            pos = (pos + 3) & ~3
            name, pos = _cdr_string(data, pos, u32)
            pos = (pos + 3) & ~3
            offset, datatype, count = point_field.unpack_from(data, 4 + pos)
            fields.append((name, offset, datatype, count))
            pos += 12
        is_bigendian, point_step, row_step, n_data = _CLOUD_STEPS[little].unpack_from(data, 4 + pos)
        pos += 16
        data_offset = 4 + pos
        if data_offset + n_data > size:
            return None
        pos += n_data
        is_dense = data[4 + pos] != 0  # IndexError past the end, as rosbags' unpack fails there
        pos += 1
    except (struct.error, ValueError, IndexError):
        return None
    if pos + 4 + 3 < size:
        return None
    return CloudWire(sec * 1_000_000_000 + nsec, frame_id, height, width, tuple(fields), is_bigendian,
                     point_step, row_step, data_offset, n_data, is_dense)
