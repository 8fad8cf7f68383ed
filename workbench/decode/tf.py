"""``/tf`` and ``/tf_static``: decoding TF messages, and a transform tree to look frames up in.

Quaternions are ``(x, y, z, w)`` as in ROS. A transform record maps points of its child frame into
its parent frame; :meth:`TransformBuffer.lookup` composes such records along the tree.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from workbench.core.errors import DecodeError
from workbench.decode.message_types import MessageTypes
from workbench.decode.records import Transform
from workbench.decode.stamp import stamp_to_ns
from workbench.io.types import RawMessage

__all__ = [
    "TF_MESSAGE",
    "TF_MESSAGE_LEGACY",
    "TransformBuffer",
    "decode_tf",
    "invert_transform",
    "matrix_to_quaternion",
    "quaternion_to_matrix",
    "slerp",
    "transform_to_matrix",
]

TF_MESSAGE: Final = "tf2_msgs/msg/TFMessage"
TF_MESSAGE_LEGACY: Final = "tf/msg/tfMessage"

FloatArray = npt.NDArray[np.float64]


def _is_static_topic(topic: str) -> bool:
    return topic.rstrip("/").endswith("tf_static")


def decode_tf(msg: RawMessage, types: MessageTypes, static: bool | None = None) -> list[Transform]:
    """Decode a ``tf2_msgs/msg/TFMessage`` or legacy ``tf/msg/tfMessage`` into its transforms.

    ``static`` marks the records as static transforms; ``None`` decides from the topic name
    (``/tf_static``). Frame ids are kept as written (legacy bags use a leading ``/``).
    """
    conn = msg.connection
    if conn.msgtype not in {TF_MESSAGE, TF_MESSAGE_LEGACY}:
        raise DecodeError(
            f"topic {conn.topic!r}: expected {TF_MESSAGE} or {TF_MESSAGE_LEGACY}, got {conn.msgtype}"
        )
    is_static = _is_static_topic(conn.topic) if static is None else static
    ros: Any = types.deserialize(msg)
    out = []
    for ts in ros.transforms:
        t, q = ts.transform.translation, ts.transform.rotation
        out.append(
            Transform(
                stamp_ns=stamp_to_ns(ts.header.stamp.sec, ts.header.stamp.nanosec),
                parent_frame=str(ts.header.frame_id),
                child_frame=str(ts.child_frame_id),
                translation_m=(float(t.x), float(t.y), float(t.z)),
                rotation_xyzw=(float(q.x), float(q.y), float(q.z), float(q.w)),
                static=is_static,
            )
        )
    return out


# -- rotation helpers ---------------------------------------------------------------------------


def _unit_quaternions(q: npt.ArrayLike) -> FloatArray:
    arr = np.asarray(q, dtype=np.float64)
    if arr.shape[-1:] != (4,):
        raise DecodeError(f"quaternion must have 4 components (x, y, z, w); got shape {arr.shape}")
    norm = np.linalg.norm(arr, axis=-1, keepdims=True)
    if not np.all(np.isfinite(norm)) or np.any(norm < 1e-12):
        raise DecodeError("quaternion is zero or not finite; cannot make a rotation from it")
    out: FloatArray = arr / norm
    return out


def quaternion_to_matrix(q_xyzw: npt.ArrayLike, *, normalised: bool = False) -> FloatArray:
    """Rotation matrices from quaternions ``(x, y, z, w)``: shape (..., 4) -> (..., 3, 3).

    The one quaternion-to-rotation of the workbench. Quaternions are normalised first (a zero or
    non-finite one raises DecodeError) unless the caller says they are ``normalised`` already: the
    twin normalises MuJoCo's ``(w, x, y, z)`` in that order, and a norm's last bit depends on the
    order of its terms (the simulator's bags must stay the same bytes).
    """
    q = np.asarray(q_xyzw, dtype=np.float64) if normalised else _unit_quaternions(q_xyzw)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty((*q.shape[:-1], 3, 3), dtype=np.float64)
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - z * w)
    out[..., 0, 2] = 2 * (x * z + y * w)
    out[..., 1, 0] = 2 * (x * y + z * w)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - x * w)
    out[..., 2, 0] = 2 * (x * z - y * w)
    out[..., 2, 1] = 2 * (y * z + x * w)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def matrix_to_quaternion(rotation: npt.ArrayLike) -> FloatArray:
    """Unit quaternion ``(x, y, z, w)`` of a rotation matrix (3, 3), with ``w >= 0`` (q and -q are
    the same rotation; this picks one).

    The inverse of :func:`quaternion_to_matrix` up to that sign. Shepperd's method: the largest of
    the trace and the diagonal picks the formula, so no branch divides by a small number.
    """
    r = np.asarray(rotation, dtype=np.float64)
    if r.shape != (3, 3):
        raise DecodeError(f"a rotation matrix must have shape (3, 3); got {r.shape}")
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    # Worked out (and normalised) in the order (w, x, y, z): the simulator's bags were made so and
    # must stay the same bytes, and a norm's last bit depends on the order of its terms.
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        wxyz = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        wxyz = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        wxyz = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        wxyz = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
    q = np.asarray(wxyz, dtype=np.float64)
    q /= np.linalg.norm(q)
    if q[0] < 0:
        q = -q
    return np.asarray(q[[1, 2, 3, 0]], dtype=np.float64)


def transform_to_matrix(translation_m: npt.ArrayLike, rotation_xyzw: npt.ArrayLike) -> FloatArray:
    """A 4x4 homogeneous matrix T with ``p_parent = T @ [p_child, 1]``."""
    out = np.eye(4)
    out[:3, :3] = quaternion_to_matrix(rotation_xyzw)
    out[:3, 3] = np.asarray(translation_m, dtype=np.float64)
    return out


def invert_transform(matrix: npt.ArrayLike) -> FloatArray:
    """Inverse of a rigid 4x4 transform (uses R^T rather than a general inverse)."""
    m = np.asarray(matrix, dtype=np.float64)
    out = np.eye(4)
    rot_t = m[:3, :3].T
    out[:3, :3] = rot_t
    out[:3, 3] = -rot_t @ m[:3, 3]
    return out


def slerp(q0_xyzw: npt.ArrayLike, q1_xyzw: npt.ArrayLike, alpha: float) -> FloatArray:
    """Spherical linear interpolation between unit quaternions along the shorter arc (alpha in [0, 1])."""
    q0 = _unit_quaternions(q0_xyzw)
    q1 = _unit_quaternions(q1_xyzw)
    dot = float(np.dot(q0, q1))
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:  # nearly parallel: linear interpolation is exact enough and stable
        out = q0 + alpha * (q1 - q0)
        return np.asarray(out / np.linalg.norm(out), dtype=np.float64)
    theta = float(np.arccos(min(dot, 1.0)))
    out = (math.sin((1.0 - alpha) * theta) * q0 + math.sin(alpha * theta) * q1) / math.sin(theta)
    return np.asarray(out, dtype=np.float64)


# -- the transform tree -------------------------------------------------------------------------


def _frame(name: str) -> str:
    return name.lstrip("/")


@dataclass(slots=True)
class _Track:
    """All dynamic samples of one child frame (sorted lazily on first lookup after an add)."""

    stamps: list[int] = field(default_factory=list)
    parents: list[str] = field(default_factory=list)
    translations: list[tuple[float, float, float]] = field(default_factory=list)
    rotations: list[tuple[float, float, float, float]] = field(default_factory=list)
    dirty: bool = True
    stamps_a: npt.NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    translations_a: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    rotations_a: FloatArray = field(default_factory=lambda: np.zeros((0, 4)))
    parents_s: list[str] = field(default_factory=list)

    def sort(self) -> None:
        order = np.argsort(np.asarray(self.stamps, dtype=np.int64), kind="stable")
        self.stamps_a = np.asarray(self.stamps, dtype=np.int64)[order]
        self.translations_a = np.asarray(self.translations, dtype=np.float64)[order]
        rot = np.asarray(self.rotations, dtype=np.float64)[order]
        self.rotations_a = rot / np.linalg.norm(rot, axis=1, keepdims=True)
        self.parents_s = [self.parents[i] for i in order]
        self.dirty = False


class TransformBuffer:
    """The transform tree of one bag: static and dynamic transforms, looked up at any time.

    Frame ids are compared without a leading ``/`` (legacy tf wrote ``/base_link``). A static
    transform of a child frame takes precedence over dynamic ones of the same child.
    """

    def __init__(self, transforms: Iterable[Transform] = ()) -> None:
        self._static: dict[str, tuple[str, FloatArray]] = {}
        self._dynamic: dict[str, _Track] = {}
        self._frames: set[str] = set()
        self.add_all(transforms)

    def add(self, transform: Transform) -> None:
        """Add one transform; raises DecodeError for a zero or non-finite rotation or translation."""
        child, parent = _frame(transform.child_frame), _frame(transform.parent_frame)
        if child == parent:
            raise DecodeError(f"transform from frame {child!r} to itself")
        if not np.all(np.isfinite(transform.translation_m)):
            raise DecodeError(f"transform {parent!r} -> {child!r} has a non-finite translation")
        _unit_quaternions(transform.rotation_xyzw)
        self._frames.update((child, parent))
        if transform.static:
            matrix = transform_to_matrix(transform.translation_m, transform.rotation_xyzw)
            self._static[child] = (parent, matrix)
            return
        track = self._dynamic.setdefault(child, _Track())
        track.stamps.append(int(transform.stamp_ns))
        track.parents.append(parent)
        track.translations.append(transform.translation_m)
        track.rotations.append(transform.rotation_xyzw)
        track.dirty = True

    def add_all(self, transforms: Iterable[Transform]) -> None:
        for t in transforms:
            self.add(t)

    def add_columns(self, stamps: Sequence[int], parents: Sequence[str], children: Sequence[str],
                    static: Sequence[bool], translations: npt.ArrayLike, rotations: npt.ArrayLike
                    ) -> list[tuple[int, Transform, DecodeError]]:
        """Add transforms given as columns (n stamps, frame names and static flags; (n, 3) translations,
        (n, 4) quaternions ``x y z w``), in row order: the same buffer as :meth:`add` of each row, about
        ten times faster for the dynamic rows. Returns the rows :meth:`add` refused, with their
        errors (index, transform, error); they are left out."""
        n = len(stamps)
        trans = np.asarray(translations, dtype=np.float64).reshape(n, 3)
        rot = np.asarray(rotations, dtype=np.float64).reshape(n, 4)
        with np.errstate(all="ignore"):
            norm = np.linalg.norm(rot, axis=1)
            plain = (np.isfinite(trans).all(axis=1) & np.isfinite(norm) & (norm >= 1e-12)
                     & ~np.asarray(static, dtype=bool))
        plain_list = plain.tolist()
        trans_rows: list[Any] = trans.tolist()
        rot_rows: list[Any] = rot.tolist()
        refused: list[tuple[int, Transform, DecodeError]] = []
        for i in range(n):
            child, parent = _frame(children[i]), _frame(parents[i])
            if not plain_list[i] or child == parent:  # what add() checks or keeps apart: row by row
                t = Transform(stamp_ns=int(stamps[i]), parent_frame=parents[i], child_frame=children[i],
                              translation_m=(trans_rows[i][0], trans_rows[i][1], trans_rows[i][2]),
                              rotation_xyzw=(rot_rows[i][0], rot_rows[i][1], rot_rows[i][2], rot_rows[i][3]),
                              static=bool(static[i]))
                try:
                    self.add(t)
                except DecodeError as err:
                    refused.append((i, t, err))
                continue
            self._frames.add(child)
            self._frames.add(parent)
            track = self._dynamic.get(child)
            if track is None:
                track = self._dynamic[child] = _Track()
            track.stamps.append(int(stamps[i]))
            track.parents.append(parent)
            track.translations.append((trans_rows[i][0], trans_rows[i][1], trans_rows[i][2]))
            track.rotations.append((rot_rows[i][0], rot_rows[i][1], rot_rows[i][2], rot_rows[i][3]))
            track.dirty = True
        return refused

    @property
    def frames(self) -> frozenset[str]:
        """Every frame id seen, without leading ``/``."""
        return frozenset(self._frames)

    def _parent_at(self, frame: str, stamp_ns: int) -> tuple[str, FloatArray] | None:
        static = self._static.get(frame)
        if static is not None:
            return static
        track = self._dynamic.get(frame)
        if track is None:
            return None
        if track.dirty:
            track.sort()
        stamps = track.stamps_a
        i = int(np.searchsorted(stamps, stamp_ns, side="right"))
        if i == 0:
            j = 0
        elif i == len(stamps):
            j = i - 1
        else:
            a, b = i - 1, i
            if track.parents_s[a] == track.parents_s[b]:
                alpha = (stamp_ns - int(stamps[a])) / (int(stamps[b]) - int(stamps[a]))
                trans = track.translations_a[a] + alpha * (track.translations_a[b] - track.translations_a[a])
                rot = slerp(track.rotations_a[a], track.rotations_a[b], alpha)
                return track.parents_s[a], transform_to_matrix(trans, rot)
            j = a if stamp_ns - int(stamps[a]) <= int(stamps[b]) - stamp_ns else b
        return track.parents_s[j], transform_to_matrix(track.translations_a[j], track.rotations_a[j])

    def _chain(self, frame: str, stamp_ns: int) -> dict[str, FloatArray]:
        """Ancestors of ``frame`` (itself first) -> T_ancestor_frame, walking up to the root."""
        out = {frame: np.eye(4)}
        cur, acc = frame, out[frame]
        while (step := self._parent_at(cur, stamp_ns)) is not None:
            parent, t_parent_cur = step
            if parent in out:
                raise DecodeError(f"the transform tree has a cycle through frame {parent!r}")
            acc = t_parent_cur @ acc
            out[parent] = acc
            cur = parent
        return out

    def lookup(self, target_frame: str, source_frame: str, stamp_ns: int) -> FloatArray:
        """The 4x4 matrix T with ``p_target = T @ [p_source, 1]`` at ``stamp_ns``.

        Dynamic links are interpolated between the two samples around ``stamp_ns`` (translation
        linearly, rotation by slerp); outside their time range the nearest sample is used.
        Raises DecodeError when a frame is unknown or the two frames are not connected.
        """
        target, source = _frame(target_frame), _frame(source_frame)
        for name in (target, source):
            if name not in self._frames:
                known = ", ".join(sorted(self._frames)[:12]) or "none"
                raise DecodeError(f"frame {name!r} is not in the transform tree (known: {known})")
        up_source = self._chain(source, stamp_ns)
        up_target = self._chain(target, stamp_ns)
        for ancestor, t_anc_target in up_target.items():
            t_anc_source = up_source.get(ancestor)
            if t_anc_source is not None:
                return invert_transform(t_anc_target) @ t_anc_source
        raise DecodeError(
            f"frames {target!r} and {source!r} are not connected in the transform tree (roots "
            f"{next(reversed(up_target))!r} and {next(reversed(up_source))!r})"
        )

    def can_transform(self, target_frame: str, source_frame: str, stamp_ns: int) -> bool:
        """Whether :meth:`lookup` would succeed."""
        try:
            self.lookup(target_frame, source_frame, stamp_ns)
        except DecodeError:
            return False
        return True
