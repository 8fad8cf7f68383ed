"""Direct readers for fixed message layouts in CDR and ROS 1 wire format.

They skip the generic deserialiser for the hot message types (a 1 kHz wrench stream is nearly all
messages of a bag). They return ``None`` whenever the bytes do not look exactly as expected;
callers then fall back to the generic deserialiser, which produces the proper error. CDR
alignment is relative to the end of the 4-byte encapsulation header.
"""

from __future__ import annotations

import struct

__all__ = ["parse_stamped_doubles"]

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
