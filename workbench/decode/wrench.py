"""``geometry_msgs/WrenchStamped`` decoding, with a direct reader for the fixed wire layout."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from workbench.core.errors import DecodeError
from workbench.decode.message_types import MessageTypes
from workbench.decode.records import Wrench
from workbench.decode.stamp import stamp_to_ns
from workbench.decode.wire import parse_stamped_doubles
from workbench.io.types import RawMessage

__all__ = [
    "WRENCH_STAMPED",
    "WrenchBatch",
    "decode_wrench",
    "decode_wrench_batch",
    "implausible_wrench",
    "split_wrench_batch",
    "wrench_from_ros",
]

WRENCH_STAMPED: Final = "geometry_msgs/msg/WrenchStamped"


def wrench_from_ros(msg: Any) -> Wrench:
    """A deserialised rosbags ``geometry_msgs/msg/WrenchStamped`` -> :class:`Wrench`."""
    f, t = msg.wrench.force, msg.wrench.torque
    return Wrench(
        header_stamp_ns=stamp_to_ns(msg.header.stamp.sec, msg.header.stamp.nanosec),
        frame_id=str(msg.header.frame_id),
        force_n=(float(f.x), float(f.y), float(f.z)),
        torque_nm=(float(t.x), float(t.y), float(t.z)),
    )


def decode_wrench(msg: RawMessage, types: MessageTypes) -> Wrench:
    """Decode one raw WrenchStamped (CDR or ROS 1): force in N, torque in N m.

    Connections whose definition has the standard layout are read straight from the bytes
    (header stamp, frame id, six float64); others, and bytes that do not fit, go through the
    generic deserialiser. Raises DecodeError naming the topic.
    """
    conn = msg.connection
    if types.has_layout(conn, WRENCH_STAMPED):
        parsed = parse_stamped_doubles(msg.data, conn.encoding, 6)
        if parsed is not None:
            stamp_ns, frame_id, v = parsed
            return Wrench(stamp_ns, frame_id, (v[0], v[1], v[2]), (v[3], v[4], v[5]))
    elif conn.msgtype != WRENCH_STAMPED:
        raise DecodeError(f"topic {conn.topic!r}: expected {WRENCH_STAMPED}, got {conn.msgtype}")
    return wrench_from_ros(types.deserialize(msg))


@dataclass(frozen=True)
class WrenchBatch:
    """Many WrenchStamped samples as columns: stamps int64 (n,), frame ids, values float64 (n, 6)."""

    header_stamp_ns: npt.NDArray[np.int64]
    frame_id: list[str]
    values: npt.NDArray[np.float64]


def decode_wrench_batch(payloads: Sequence[bytes], encoding: str) -> WrenchBatch | None:
    """Decode many standard-layout WrenchStamped payloads at once (about 30 times faster than one
    by one). Returns ``None`` unless every payload has the fixed layout in ``encoding`` ("cdr" or
    "ros1"); the caller then decodes one by one with :func:`decode_wrench`. Row order is kept."""
    batch, rejected = split_wrench_batch(payloads, encoding)
    return None if rejected.size else batch


def split_wrench_batch(payloads: Sequence[bytes], encoding: str
                       ) -> tuple[WrenchBatch, npt.NDArray[np.intp]]:
    """Decode the standard-layout WrenchStamped payloads of many at once; set the others aside.

    Returns the batch of the payloads that have the fixed layout in ``encoding`` ("cdr" or "ros1"),
    in their order, and the indices (into ``payloads``, ascending) of those that do not: decode those
    one by one with :func:`decode_wrench`, which deserialises them or raises DecodeError. One odd
    payload (a truncated message, another frame id) costs only its own group, not the whole batch.
    """
    n = len(payloads)
    none = np.zeros(0, np.intp)
    if n == 0:
        return WrenchBatch(np.zeros(0, np.int64), [], np.zeros((0, 6))), none
    if len(set(map(len, payloads))) == 1:
        # The usual stream: one length and one frame id, parsed as one block of rows.
        block = np.frombuffer(b"".join(payloads), np.uint8).reshape(n, len(payloads[0]))
        whole = _parse_rows(block, encoding)
        if whole is not None:
            return WrenchBatch(whole[0], [whole[1]] * n, whole[2]), none
    stamps = np.empty(n, np.int64)
    values = np.empty((n, 6), np.float64)
    frames: list[str] = [""] * n
    ok = np.zeros(n, np.bool_)
    # Rows of one group share length and frame id, hence one layout.
    groups: dict[tuple[int, bytes], list[int]] = {}
    for i, p in enumerate(payloads):
        if len(p) < 16:
            continue
        little = encoding == "ros1" or p[1] == 1
        slen = int.from_bytes(p[12:16], "little" if little else "big")
        groups.setdefault((len(p), p[12:16 + min(slen, 256)]), []).append(i)
    for (length, _key), idx in groups.items():
        rows = np.frombuffer(b"".join(payloads[i] for i in idx), np.uint8).reshape(len(idx), length)
        parsed = _parse_rows(rows, encoding)
        if parsed is None:
            continue
        stamp, frame, vals = parsed
        stamps[idx] = stamp
        values[idx] = vals
        ok[idx] = True
        for i in idx:
            frames[i] = frame
    if ok.all():
        return WrenchBatch(stamps, frames, values), none
    kept = np.flatnonzero(ok)
    return (WrenchBatch(stamps[kept], [frames[i] for i in kept], values[kept]),
            np.flatnonzero(~ok))


_SQRT3: Final = 3.0 ** 0.5


def implausible_wrench(values: npt.NDArray[np.float64], max_force_n: float, max_torque_nm: float
                       ) -> npt.NDArray[np.bool_]:
    """Rows of ``values`` (n, 6: force N, torque N m) that no sensor measured: a non-finite
    component, or a force or torque vector longer than its limit. Never warns (2.9e229 included)."""
    mags = np.abs(values)
    force, torque = mags[:, :3], mags[:, 3:]
    # The usual block: every component small enough that no vector can be too long (a NaN makes
    # max() NaN and fails this test).
    if force.max(initial=0.0) * _SQRT3 <= max_force_n and torque.max(initial=0.0) * _SQRT3 <= max_torque_nm:
        return np.zeros(values.shape[0], np.bool_)
    # A component beyond the limit decides without squaring (no overflow), and NaN compares False,
    # so the finite test comes first and the norms only see values below the limits.
    bad: npt.NDArray[np.bool_] = np.logical_not(np.isfinite(values).all(axis=1))
    bad |= (force > max_force_n).any(axis=1)
    bad |= (torque > max_torque_nm).any(axis=1)
    if bad.any():
        force = np.where(bad[:, None], 0.0, force)
        torque = np.where(bad[:, None], 0.0, torque)
    with np.errstate(over="ignore"):  # only reachable with limits near the float64 range
        bad |= np.einsum("ij,ij->i", force, force) > max_force_n * max_force_n
        bad |= np.einsum("ij,ij->i", torque, torque) > max_torque_nm * max_torque_nm
    return bad


def _parse_rows(rows: npt.NDArray[np.uint8], encoding: str
                ) -> tuple[npt.NDArray[np.int64], str, npt.NDArray[np.float64]] | None:
    """Rows of equal-length payloads with one frame id; ``None`` when they do not fit exactly."""
    length = rows.shape[1]
    if encoding == "cdr":
        if length < 16 or not (rows[:, 0] == 0).all() or not (rows[:, 1] == rows[0, 1]).all():
            return None
        little = bool(rows[0, 1])
        order = "<" if little else ">"
        head = np.ascontiguousarray(rows[:, 4:16]).view(f"{order}u4")
        sec = head[:, 0].view(f"{order}i4").astype(np.int64)
        nsec, slen = head[:, 1].astype(np.int64), head[:, 2]
        s = int(slen[0])
        if not (slen == s).all():
            return None
        pos = 4 + ((12 + s + 7) & ~7)
        end = pos + 48
        if not end <= length <= end + 3 or s < 1:
            return None
        name = rows[0, 16:16 + s - 1]
    elif encoding == "ros1":
        if length < 16:
            return None
        order = "<"
        head = np.ascontiguousarray(rows[:, :16]).view("<u4")
        sec, nsec, slen = head[:, 1].astype(np.int64), head[:, 2].astype(np.int64), head[:, 3]
        s = int(slen[0])
        if not (slen == s).all():
            return None
        pos = 16 + s
        if pos + 48 != length:
            return None
        name = rows[0, 16:16 + s]
    else:
        return None
    if name.size and not (rows[:, 16:16 + name.size] == name).all():
        return None
    try:
        frame = name.tobytes().decode("utf-8")
    except UnicodeDecodeError:
        return None
    vals = np.ascontiguousarray(rows[:, pos:pos + 48]).view(f"{order}f8").astype(np.float64)
    return sec * 1_000_000_000 + nsec, frame, vals
