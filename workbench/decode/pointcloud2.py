"""Vectorised ``sensor_msgs/PointCloud2`` decoding.

The point buffer is viewed through a numpy structured dtype built from the PointFields (no copy),
then x, y, z are copied once into a contiguous float32 (N, 3) array. Invalid points (NaN or inf in
any coordinate) are dropped with one 1-D mask per field, which is several times faster than masking
rows of a 2-D array. Every PointField datatype, ``count > 1``, gaps between fields, ``point_step``
and ``row_step`` padding, big-endian data and organised clouds (``height > 1``) are handled.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final, Protocol

import numpy as np
import numpy.typing as npt

from workbench.core.errors import DecodeError
from workbench.decode.message_types import MessageTypes
from workbench.decode.records import PointCloud
from workbench.decode.wire import CloudWire, parse_pointcloud2_cdr
from workbench.io.types import RawMessage

__all__ = [
    "POINTCLOUD2",
    "POINTFIELD_DTYPES",
    "PointFieldSpec",
    "decode_pointcloud2",
    "pointcloud_from_buffer",
    "pointcloud_from_ros",
    "xyz_bounds",
]

POINTCLOUD2: Final = "sensor_msgs/msg/PointCloud2"

POINTFIELD_DTYPES: Final[dict[int, str]] = {
    1: "i1",  # INT8
    2: "u1",  # UINT8
    3: "i2",  # INT16
    4: "u2",  # UINT16
    5: "i4",  # INT32
    6: "u4",  # UINT32
    7: "f4",  # FLOAT32
    8: "f8",  # FLOAT64
}
"""``sensor_msgs/PointField`` datatype constant -> numpy type code (byte order added per cloud)."""

_PACKED_COLOUR = ("rgb", "rgba")
_CHANNELS = ("r", "g", "b")


class PointFieldLike(Protocol):
    """Anything with the four attributes of a ``sensor_msgs/PointField`` (rosbags' class too)."""

    @property
    def name(self) -> str: ...
    @property
    def offset(self) -> int: ...
    @property
    def datatype(self) -> int: ...
    @property
    def count(self) -> int: ...


@dataclass(frozen=True, slots=True)
class PointFieldSpec:
    """One ``sensor_msgs/PointField``: ``offset`` in bytes from the start of a point."""

    name: str
    offset: int
    datatype: int
    count: int = 1


@dataclass(frozen=True, slots=True)
class _Field:
    name: str
    offset: int
    dtype: np.dtype[Any]
    count: int


def _layout(fields: Sequence[PointFieldLike], point_step: int, byteorder: str) -> dict[str, _Field]:
    """Usable fields by name: known datatype, inside ``point_step``; first of duplicate names wins.

    Packed colours are read as uint32 (their float32 bits are the colour bytes). Layouts repeat from
    message to message, so they are cached by their description (the result must not be mutated).
    """
    key = (tuple((str(f.name), int(f.offset), int(f.datatype), int(f.count)) for f in fields), point_step,
           byteorder)
    cached = _LAYOUTS.get(key)
    if cached is None:
        cached = _build_layout(fields, point_step, byteorder)
        if len(_LAYOUTS) < 256:
            _LAYOUTS[key] = cached
    return cached


_LAYOUTS: dict[tuple[object, ...], dict[str, _Field]] = {}


def _build_layout(fields: Sequence[PointFieldLike], point_step: int, byteorder: str) -> dict[str, _Field]:
    out: dict[str, _Field] = {}
    for f in fields:
        name = str(f.name)
        code = POINTFIELD_DTYPES.get(int(f.datatype))
        count = max(int(f.count), 1)  # some writers put count 0 for a scalar
        if name in out or not name:
            continue
        if code is None:
            if name in {"x", "y", "z"}:
                raise DecodeError(
                    f"PointCloud2 field {name!r} has unknown datatype {f.datatype} (expected 1..8)"
                )
            continue
        if name in _PACKED_COLOUR and code in {"f4", "i4"}:
            code = "u4"
        dtype = np.dtype(byteorder + code)
        offset = int(f.offset)
        if offset < 0 or offset + dtype.itemsize * count > point_step:
            if name in {"x", "y", "z"}:
                raise DecodeError(
                    f"PointCloud2 field {name!r} (offset {offset}, {count} x {dtype.itemsize} bytes) does "
                    f"not fit in point_step {point_step}"
                )
            continue
        out[name] = _Field(name, offset, dtype, count)
    missing = [c for c in ("x", "y", "z") if c not in out]
    if missing:
        have = ", ".join(repr(str(f.name)) for f in fields) or "none"
        raise DecodeError(f"PointCloud2 has no {'/'.join(missing)} field(s) (fields: {have})")
    return out


_FLOAT32: Final = np.dtype(np.float32)


def _as_float32(col: npt.NDArray[Any]) -> npt.NDArray[np.float32]:
    """``col`` as native float32: a view when it already is, otherwise a converted copy."""
    if col.dtype == _FLOAT32:
        return col
    with np.errstate(over="ignore"):  # float64 beyond float32 range becomes inf, then dropped
        return col.astype(np.float32)



_NATIVE_F4 = np.dtype(np.float32)


Bounds = tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]


_WIDE_POINTS: Final = 1024


def xyz_bounds(xyz: npt.NDArray[np.float32]) -> Bounds:
    """Per-axis (min, max) of contiguous (N, 3) points; NaN or inf show in the result (no warning).

    The points are reduced 1024 at a time (rows of 3072 values) so that numpy's inner loop runs
    long and contiguous: about twice as fast as rows of 64 points, and 50 to 100 times faster than
    axis-0 reductions of the (N, 3) array. A tail shorter than a row is covered by one row that
    overlaps the previous one (min and max do not mind seeing points twice).
    """
    pts = np.ascontiguousarray(xyz)
    n = pts.shape[0]
    if n < _WIDE_POINTS:
        if n == 0:
            return (np.full(3, np.inf, dtype=pts.dtype), np.full(3, -np.inf, dtype=pts.dtype))
        cols = [pts[:, i] for i in range(3)]
        return (np.array([c.min() for c in cols], dtype=pts.dtype),
                np.array([c.max() for c in cols], dtype=pts.dtype))
    k = n - n % _WIDE_POINTS
    wide = pts[:k].reshape(-1, 3 * _WIDE_POINTS)
    lo = np.minimum.reduce(wide, axis=0)
    hi = np.maximum.reduce(wide, axis=0)
    if k < n:
        tail = pts[n - _WIDE_POINTS:].reshape(-1)
        np.minimum(lo, tail, out=lo)
        np.maximum(hi, tail, out=hi)
    lo = np.minimum.reduce(lo.reshape(-1, 192), axis=0)
    hi = np.maximum.reduce(hi.reshape(-1, 192), axis=0)
    return lo.reshape(64, 3).min(axis=0), hi.reshape(64, 3).max(axis=0)


def _packed_xyz(layout: dict[str, _Field], buf: npt.NDArray[np.uint8], n: int, point_step: int,
                contiguous_rows: bool, dense_hint: bool
                ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.bool_] | None, Bounds | None] | None:
    """Fast path for the common layout: x, y, z native float32 next to each other in each point.

    One copy of the three columns, then the bounds. ``None`` when the layout is anything else (the
    general path handles it). Which check runs first follows the message's ``is_dense`` flag, only
    for speed: a dense cloud gets its bounds straight away (finite bounds prove every point finite),
    another is tested for finiteness first (one flat pass whose result also finds the invalid
    points). Either way NaN and inf points are dropped.
    """
    x, y, z = layout["x"], layout["y"], layout["z"]
    if not (contiguous_rows and n > 0 and buf.size >= n * point_step
            and y.offset == x.offset + 4 and z.offset == x.offset + 8
            and x.count == y.count == z.count == 1
            and x.dtype == y.dtype == z.dtype == _NATIVE_F4):
        return None
    # Copying 12-byte void items is about 4x faster than a strided float32 (n, 3) copy, and always
    # copies (the result never aliases the message buffer).
    triple = np.dtype({"names": ["p"], "formats": ["V12"], "offsets": [x.offset], "itemsize": point_step})
    items = np.ndarray(shape=(n,), dtype=triple, buffer=buf)["p"]
    if not dense_hint and point_step == _QUAD_STEP and x.offset in (0, 4):
        return _quad_xyz(buf, items, n, x.offset)
    raw = items.copy()
    xyz = raw.view(np.float32).reshape(n, 3)
    finite: npt.NDArray[np.bool_] | None = None
    if dense_hint:
        lo, hi = xyz_bounds(xyz)
        if np.isfinite(lo).all() and np.isfinite(hi).all():
            return xyz, None, (lo, hi)
    else:
        finite = np.isfinite(xyz.reshape(-1))
        if finite.all():
            return xyz, None, xyz_bounds(xyz)
    if finite is None:
        finite = np.isfinite(xyz.reshape(-1))
    # The coordinates that are not finite (from one flat pass) mark their points invalid: several
    # times faster than AND-ing the three strided columns of a (n, 3) mask. Then the 12-byte items
    # of the valid points are compacted (~8x faster than row indexing a float32 (n, 3) array).
    valid = np.ones(n, dtype=np.bool_)
    valid[np.flatnonzero(~finite) // 3] = False
    kept = raw[valid].view(np.float32).reshape(-1, 3)
    return kept, valid, (xyz_bounds(kept) if kept.shape[0] else None)


_QUAD_STEP: Final = 16


def _quad_xyz(buf: npt.NDArray[np.uint8], items: npt.NDArray[Any], n: int, x_offset: int
              ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.bool_] | None, Bounds | None]:
    """:func:`_packed_xyz` for 16-byte points of four float32 slots, x, y, z among them.

    The four slots of every point are tested in one flat pass over the message buffer and their
    flags read as one uint32 per point, so the valid points are known before anything is copied
    and are copied once (instead of a copy, a test of the copy and a compaction: 10 to 15 % less
    time for a cloud with invalid points).
    """
    flags = np.isfinite(buf[: _QUAD_STEP * n].view(np.float32)).view("<u4")
    want = 0x010101 << (2 * x_offset)  # one flag byte per slot, x's first; little-endian words
    valid: npt.NDArray[np.bool_] = (flags & want) == want
    if valid.all():
        xyz = items.copy().view(np.float32).reshape(n, 3)
        return xyz, None, xyz_bounds(xyz)
    kept = items[valid].view(np.float32).reshape(-1, 3)
    return kept, valid, (xyz_bounds(kept) if kept.shape[0] else None)


def pointcloud_from_buffer(
    fields: Sequence[PointFieldLike],
    data: memoryview | bytes | bytearray | npt.NDArray[np.uint8],
    *,
    width: int,
    height: int,
    point_step: int,
    row_step: int,
    is_bigendian: bool,
    header_stamp_ns: int = 0,
    frame_id: str = "",
    extra_fields: bool = True,
    is_dense: bool = True,
) -> PointCloud:
    """Decode a PointCloud2 point buffer described by plain parameters.

    Returns a :class:`PointCloud` with ``xyz`` float32 (n_valid, 3) holding the points whose x, y
    and z are all finite, in row-major order. ``fields`` of the result: ``intensity`` float32
    (n_valid,), ``rgb`` uint8 (n_valid, 3) from a packed ``rgb``/``rgba`` field or from separate
    UINT8 ``r``, ``g``, ``b`` fields, and every other field in native byte order, shape (n_valid,)
    or (n_valid, count); ``extra_fields=False`` decodes xyz only and leaves ``fields`` empty. All
    arrays are copies: ``data`` may be reused.

    ``is_dense`` is the message's flag; it only decides which check runs first (see
    :func:`_packed_xyz`), NaN and inf points are dropped whatever it says.

    ``row_step`` is used only when ``height > 1`` (some writers leave it wrong for unorganised
    clouds). PointField ``count`` 0 is read as 1; fields with an unknown datatype, or reaching past
    ``point_step``, are skipped (DecodeError when that is x, y or z).

    Raises DecodeError when x, y or z is missing or does not fit, or ``data`` is shorter than the
    declared layout.
    """
    width, height, point_step, row_step = int(width), int(height), int(point_step), int(row_step)
    if width < 0 or height < 0:
        raise DecodeError(f"PointCloud2 has negative size {height} x {width}")
    if point_step <= 0:
        raise DecodeError(f"PointCloud2 point_step must be positive; got {point_step}")
    layout = _layout(fields, point_step, ">" if is_bigendian else "<")
    n = width * height
    row_bytes = width * point_step
    if height > 1 and row_step < row_bytes:
        raise DecodeError(
            f"PointCloud2 row_step {row_step} is smaller than width x point_step = {width} x {point_step}"
        )
    needed = 0 if n == 0 else (height - 1) * row_step + row_bytes
    buf = np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data.reshape(-1)
    if buf.dtype != np.uint8:
        buf = buf.view(np.uint8)
    if buf.size < needed:
        raise DecodeError(
            f"PointCloud2 data holds {buf.size} bytes, but {height} x {width} points of {point_step} bytes "
            f"(row_step {row_step}) need {needed}"
        )
    dtype = np.dtype(
        {
            "names": [f.name for f in layout.values()],
            "formats": [f.dtype if f.count == 1 else (f.dtype, (f.count,)) for f in layout.values()],
            "offsets": [f.offset for f in layout.values()],
            "itemsize": point_step,
        }
    )
    if n == 0:
        rec = np.zeros(0, dtype=dtype)
    elif height == 1 or row_step == row_bytes:
        rec = np.ndarray(shape=(n,), dtype=dtype, buffer=buf, strides=(point_step,))
    else:
        rec = np.ndarray(shape=(height, width), dtype=dtype, buffer=buf, strides=(row_step, point_step))

    def column(name: str) -> npt.NDArray[Any]:
        col = rec[name]
        if layout[name].count > 1:
            col = col[..., 0]
        return col.reshape(-1)  # a view for 1-D records, a copy for padded rows

    mask: npt.NDArray[np.bool_] | None
    bounds: Bounds | None = None
    fast = _packed_xyz(layout, buf, n, point_step, height == 1 or row_step == row_bytes, is_dense)
    if fast is not None:
        xyz, mask, bounds = fast
        n_valid = xyz.shape[0]
    else:
        # Validity is judged in float32: a float64 beyond float32 range is no usable point either.
        cx, cy, cz = (_as_float32(column(c)) for c in ("x", "y", "z"))
        valid = np.isfinite(cx)
        valid &= np.isfinite(cy)
        valid &= np.isfinite(cz)
        n_valid = int(np.count_nonzero(valid))
        mask = None if n_valid == n else valid
        xyz = np.empty((n_valid, 3), dtype=np.float32)
        for i, col in enumerate((cx, cy, cz)):
            xyz[:, i] = col if mask is None else col[mask]

    out: dict[str, npt.NDArray[np.generic]] = {}
    if not extra_fields:
        return PointCloud(int(header_stamp_ns), frame_id, width, height, xyz, n, out, bounds)

    def take(col: npt.NDArray[Any], dtype: npt.DTypeLike) -> npt.NDArray[Any]:
        with np.errstate(over="ignore"):  # e.g. a float64 intensity beyond float32 range -> inf
            if mask is None:
                return np.array(col, dtype=dtype, copy=True)
            return np.asarray(col[mask], dtype=dtype)

    used = {"x", "y", "z"}
    if "intensity" in layout:
        out["intensity"] = take(column("intensity"), np.float32)
        used.add("intensity")
    packed = next((c for c in _PACKED_COLOUR if c in layout and layout[c].dtype.itemsize == 4), None)
    if packed is not None:
        bits = take(column(packed), np.uint32)
        rgb = np.empty((bits.shape[0], 3), dtype=np.uint8)
        rgb[:, 0] = bits >> 16
        rgb[:, 1] = bits >> 8
        rgb[:, 2] = bits
        out["rgb"] = rgb
        used.update(c for c in _PACKED_COLOUR if c in layout)
    elif all(c in layout and layout[c].dtype == np.dtype(np.uint8) for c in _CHANNELS):
        rgb = np.empty((n_valid, 3), dtype=np.uint8)
        for i, c in enumerate(_CHANNELS):
            rgb[:, i] = column(c) if mask is None else column(c)[mask]
        out["rgb"] = rgb
        used.update(_CHANNELS)
    for name, f in layout.items():
        if name in used or name in out:
            continue
        col = rec[name].reshape((n, f.count)) if f.count > 1 else rec[name].reshape(-1)
        out[name] = take(col, f.dtype.newbyteorder("="))
    return PointCloud(
        bounds_m=bounds,
        header_stamp_ns=int(header_stamp_ns),
        frame_id=frame_id,
        width=width,
        height=height,
        xyz=xyz,
        n_points=n,
        fields=out,
    )


def pointcloud_from_ros(msg: Any, *, extra_fields: bool = True) -> PointCloud:
    """Decode a deserialised rosbags ``sensor_msgs/msg/PointCloud2`` (ROS 1 or ROS 2) object."""
    stamp = msg.header.stamp
    return pointcloud_from_buffer(
        msg.fields,
        msg.data,
        width=msg.width,
        height=msg.height,
        point_step=msg.point_step,
        row_step=msg.row_step,
        is_bigendian=bool(msg.is_bigendian),
        header_stamp_ns=int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec),
        frame_id=str(msg.header.frame_id),
        extra_fields=extra_fields,
        is_dense=bool(msg.is_dense),
    )


def _pointcloud_from_wire(wire: CloudWire, message: memoryview | bytes, *, extra_fields: bool) -> PointCloud:
    """:func:`pointcloud_from_ros` of the message :func:`parse_pointcloud2_cdr` read as ``wire``."""
    data = np.frombuffer(message, dtype=np.uint8, count=wire.data_size, offset=wire.data_offset)
    if not message[1]:  # big-endian: rosbags hands over a swapped copy (bytes swap to themselves)
        data = data.byteswap()
    return pointcloud_from_buffer(
        [PointFieldSpec(*f) for f in wire.fields], data, width=wire.width, height=wire.height,
        point_step=wire.point_step, row_step=wire.row_step, is_bigendian=wire.is_bigendian,
        header_stamp_ns=wire.header_stamp_ns, frame_id=wire.frame_id, extra_fields=extra_fields,
        is_dense=wire.is_dense)


def decode_pointcloud2(msg: RawMessage, types: MessageTypes, *, extra_fields: bool = True) -> PointCloud:
    """Decode one raw ``sensor_msgs/msg/PointCloud2`` message (see :func:`pointcloud_from_buffer`).

    ``extra_fields=False`` decodes xyz only (cheaper when intensity and colour are not needed).

    A CDR message of a connection with the standard layout is read by
    :func:`~workbench.decode.wire.parse_pointcloud2_cdr` (as fast per message as rosbags, and without
    the 15 ms of generating rosbags' deserialiser at the first cloud of a process); others, and bytes
    that reader refuses, are deserialised by rosbags. Either way the point buffer is not copied.
    DecodeError messages name the topic.
    """
    conn = msg.connection
    if conn.msgtype != POINTCLOUD2:
        raise DecodeError(f"topic {conn.topic!r}: expected {POINTCLOUD2}, got {conn.msgtype}")
    wire = parse_pointcloud2_cdr(msg.data) if conn.encoding == "cdr" and types.has_layout(conn, POINTCLOUD2) \
        else None
    ros = types.deserialize(msg) if wire is None else None
    try:
        if wire is not None:
            return _pointcloud_from_wire(wire, msg.data, extra_fields=extra_fields)
        return pointcloud_from_ros(ros, extra_fields=extra_fields)
    except DecodeError as err:
        raise DecodeError(f"topic {conn.topic!r} at {msg.log_time_ns} ns: {err}") from err
