"""A run as an MCAP file of Foxglove's well-known protobuf schemas, for the Foxglove app.

Written with ``mcap-protobuf-support`` (the ``mcap`` writer the workbench already reads bags with,
plus one schema registration per message class) and the ``foxglove-schemas-protobuf`` classes:
pure Python, no native SDK, byte-for-byte the same file for the same run (every log and publish
time is a stamp of the run, never the wall clock), and the reading side decodes with the very same
classes. Channels (:data:`CHANNELS`; a second cloud or wrench topic gets its topic appended):

``/workbench/cloud``  ``foxglove.PointCloud``, one per stored frame, in the robot frame; fields
    x, y, z (float32), red, green, blue, alpha (uint8: the obstacle's colour) and obstacle (int32:
    the obstacle's index, -1 ground).
``/workbench/obstacles``  ``foxglove.SceneUpdate``, one per stored frame: it deletes the previous
    frame's entities, then one entity per obstacle: its box (VPP class colour), the surface normal
    as an arrow from the box's bottom face, a text label, and for the target a highlighted outline.
``/tf``, ``/tf_static``  ``foxglove.FrameTransforms`` of the bag's tf, one message per stamp.
``/workbench/force``  ``foxglove.JointStates``, one per force sample, four named entries fx, fy,
    fz and f_abs whose ``effort`` is the force in newtons (``joints[0].effort`` .. ``joints[3]``).
    Foxglove has no well-known wrench or named-scalar schema; JointStates is the one that carries
    several named, timestamped scalars in one message, so the four curves share a stamp and plot
    from one topic (the shipped layout does), and "effort (N)" is what the numbers are.
``/workbench/events``  ``foxglove.Log``: each push's onset, peak and end.
``/workbench/labels``  ``foxglove.Log`` at the run's start: its labels.

MCAP metadata records ``workbench`` (run id, bag, feature config, model), ``labels`` and
``push_events``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np
from foxglove_schemas_protobuf.ArrowPrimitive_pb2 import ArrowPrimitive
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointState_pb2 import JointState
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneEntityDeletion_pb2 import SceneEntityDeletion
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.TextPrimitive_pb2 import TextPrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from mcap_protobuf.writer import Writer

from workbench.viewer.scene import (
    HIGHLIGHT_RGBA,
    NORMAL_RGBA,
    CloudFrame,
    ObstacleView,
    RunScene,
    obstacle_rgba,
    point_colours,
)

__all__ = ["CHANNELS", "FORCE_NAMES", "channel_name", "write_mcap"]

CHANNELS: Final = {"cloud": "/workbench/cloud", "obstacles": "/workbench/obstacles", "tf": "/tf",
                   "tf_static": "/tf_static", "force": "/workbench/force", "events": "/workbench/events",
                   "labels": "/workbench/labels"}
"""The channel of each kind of content (of the first cloud and wrench topic)."""
FORCE_NAMES: Final = ("fx", "fy", "fz", "f_abs")
"""The names of the ``/workbench/force`` entries, in order."""

_POINT_DTYPE: Final = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"),
                                ("blue", "u1"), ("alpha", "u1"), ("obstacle", "<i4")])
_FIELD_TYPES: Final = {"<f4": PackedElementField.FLOAT32, "|u1": PackedElementField.UINT8,
                       "<i4": PackedElementField.INT32}
_ARROW_M: Final = 0.25


def channel_name(kind: str, topic: str, primary: str) -> str:
    """The channel of ``kind`` for the bag's ``topic``: the plain name for the ``primary`` topic,
    with the topic appended for any other (``/workbench/cloud/camera2/points``)."""
    base = CHANNELS[kind]
    return base if topic == primary else base + (topic if topic.startswith("/") else f"/{topic}")


def write_mcap(scene: RunScene, path: Path) -> Path:
    """Write ``scene`` to the MCAP file ``path`` (see the module docstring) and return the path."""
    with path.open("wb") as fh, Writer(fh) as writer:
        for topic, stamp_ns, message in _messages(scene):
            writer.write_message(topic, message, log_time=stamp_ns, publish_time=stamp_ns)
        writer.add_metadata("workbench", {k: str(v) for k, v in scene.metadata.items()})
        writer.add_metadata("labels", {k: str(v) for k, v in scene.labels.items()})
        writer.add_metadata("push_events", {f"{p.topic}#{p.event}": json.dumps(
            {"onset_ns": p.onset_ns, "peak_ns": p.peak_ns, "end_ns": p.end_ns, "f_max_n": p.f_max_n,
             "outcome_guess": p.outcome_guess}) for p in scene.pushes})
    return path


def _messages(scene: RunScene) -> Iterator[tuple[str, int, Any]]:
    """(channel, log time ns, message) of the whole run, in time order (stable within a stamp)."""
    out: list[tuple[int, int, str, Any]] = []  # (time, order, channel, message)

    def put(channel: str, stamp_ns: int, message: Any) -> None:
        out.append((stamp_ns, len(out), channel, message))

    put(CHANNELS["labels"], scene.start_ns, _log(scene.start_ns, f"labels: {scene.label_text()}",
                                                 f"{scene.name} labels"))
    topics = scene.cloud_topics()
    for frame in scene.frames:
        primary = topics[0]
        put(channel_name("cloud", frame.topic, primary), frame.stamp_ns, _cloud(frame, scene.robot_frame))
        put(channel_name("obstacles", frame.topic, primary), frame.stamp_ns, _scene_update(frame,
                                                                                           scene.robot_frame))
    for static, stamp_ns, group in _tf_groups(scene):
        put(CHANNELS["tf_static" if static else "tf"], stamp_ns, group)
    forces = scene.forces
    for series in forces:
        channel = channel_name("force", series.topic, forces[0].topic)
        mags = series.magnitude_n
        for i, t in enumerate(series.stamp_ns.tolist()):
            put(channel, t, _force(t, series.force_n[i], float(mags[i])))
    for push in scene.pushes:
        for t, text in push.messages():
            put(CHANNELS["events"], t, _log(t, text, push.topic))
    out.sort(key=lambda m: (m[0], m[1]))
    for stamp_ns, _, channel, message in out:
        yield channel, stamp_ns, message


def _stamp(message: Any, stamp_ns: int) -> None:
    message.timestamp.FromNanoseconds(int(stamp_ns))


def _color(rgba: Sequence[float], alpha: float | None = None) -> Color:
    r, g, b, a = rgba
    return Color(r=r, g=g, b=b, a=a if alpha is None else alpha)


def _pose(xyz: Sequence[float], quat_xyzw: Sequence[float] = (0.0, 0.0, 0.0, 1.0)) -> Pose:
    return Pose(position=Vector3(x=xyz[0], y=xyz[1], z=xyz[2]),
                orientation=Quaternion(x=quat_xyzw[0], y=quat_xyzw[1], z=quat_xyzw[2], w=quat_xyzw[3]))


def _log(stamp_ns: int, text: str, name: str) -> Log:
    msg = Log(level=Log.INFO, message=text, name=name)
    _stamp(msg, stamp_ns)
    return msg


def _cloud(frame: CloudFrame, robot_frame: str) -> PointCloud:
    owner, colours = point_colours(frame)
    packed = np.zeros(len(owner), dtype=_POINT_DTYPE)
    for i, axis in enumerate("xyz"):
        packed[axis] = frame.points_m[:, i]
    for i, name in enumerate(("red", "green", "blue", "alpha")):
        packed[name] = colours[:, i]
    packed["obstacle"] = owner
    assert _POINT_DTYPE.fields is not None
    fields = [PackedElementField(name=name, offset=int(spec[1]), type=_FIELD_TYPES[spec[0].str])
              for name, spec in _POINT_DTYPE.fields.items()]
    msg = PointCloud(frame_id=robot_frame, pose=_pose((0.0, 0.0, 0.0)), point_stride=_POINT_DTYPE.itemsize,
                     fields=fields, data=packed.tobytes())
    _stamp(msg, frame.stamp_ns)
    return msg


def _scene_update(frame: CloudFrame, robot_frame: str) -> SceneUpdate:
    """The frame's obstacles, after deleting the previous frame's (a frame may have fewer)."""
    deletion = SceneEntityDeletion(type=SceneEntityDeletion.ALL)
    _stamp(deletion, frame.stamp_ns)
    return SceneUpdate(deletions=[deletion],
                       entities=[_entity(ob, frame.stamp_ns, robot_frame) for ob in frame.obstacles])


def _entity(ob: ObstacleView, stamp_ns: int, robot_frame: str) -> SceneEntity:
    cx, cy, cz = ob.centre_m
    dx, dy, dz = ob.size_m
    cube = CubePrimitive(pose=_pose(ob.centre_m), size=Vector3(x=dx, y=dy, z=dz),
                         color=_color(obstacle_rgba(ob), 0.6 if ob.is_target else 0.3))
    text = TextPrimitive(pose=_pose((cx, cy, cz + dz / 2 + 0.08)), billboard=True, font_size=14.0,
                         scale_invariant=True, text=ob.label(),
                         color=_color(HIGHLIGHT_RGBA if ob.is_target else (1.0, 1.0, 1.0, 1.0)))
    arrows = []
    if ob.has_normal:
        arrows.append(ArrowPrimitive(pose=_pose(ob.base_m, _quat_from_x(ob.normal)),
                                     shaft_length=_ARROW_M * 0.75, shaft_diameter=0.01,
                                     head_length=_ARROW_M * 0.25, head_diameter=0.03,
                                     color=_color(NORMAL_RGBA)))
    lines = [_outline(ob)] if ob.is_target else []
    entity = SceneEntity(frame_id=robot_frame, id=f"obstacle-{ob.obstacle}", cubes=[cube], texts=[text],
                         arrows=arrows, lines=lines)
    entity.metadata.add(key="vpp_class", value=ob.vpp_class)
    entity.metadata.add(key="is_target", value=str(ob.is_target).lower())
    _stamp(entity, stamp_ns)
    return entity


def _outline(ob: ObstacleView) -> LinePrimitive:
    """The box's twelve edges (a line list), in the highlight colour: the target."""
    c = np.asarray(ob.centre_m)
    h = np.asarray(ob.size_m) / 2
    signs = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
    corners = [c + h * np.array((sx, sy, sz)) for sz in (-1, 1) for sx, sy in signs]
    edges = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7)]
    points = [Point3(x=float(corners[i][0]), y=float(corners[i][1]), z=float(corners[i][2]))
              for edge in edges for i in edge]
    return LinePrimitive(type=LinePrimitive.LINE_LIST, pose=_pose((0.0, 0.0, 0.0)), thickness=3.0,
                         scale_invariant=True, points=points, color=_color(HIGHLIGHT_RGBA))


def _quat_from_x(v: Sequence[float]) -> tuple[float, float, float, float]:
    """The unit quaternion (x, y, z, w) turning +x onto the direction of ``v`` (an arrow's pose)."""
    d = np.asarray(v, dtype=np.float64)
    d = d / np.linalg.norm(d)
    axis = np.cross([1.0, 0.0, 0.0], d)
    s, c = float(np.linalg.norm(axis)), float(d[0])
    if s < 1e-12:
        return (0.0, 0.0, 0.0, 1.0) if c > 0 else (0.0, 0.0, 1.0, 0.0)
    half = math.atan2(s, c) / 2
    ax = axis / s * math.sin(half)
    return (float(ax[0]), float(ax[1]), float(ax[2]), math.cos(half))


def _tf_groups(scene: RunScene) -> Iterator[tuple[bool, int, FrameTransforms]]:
    """The tf as one FrameTransforms per (static, stamp); static ones are logged at the run's start."""
    groups: dict[tuple[bool, int], list[FrameTransform]] = {}
    for t in scene.transforms:
        (tx, ty, tz), (qx, qy, qz, qw) = t.translation_m, t.rotation_xyzw
        ft = FrameTransform(parent_frame_id=t.parent_frame, child_frame_id=t.child_frame,
                            translation=Vector3(x=tx, y=ty, z=tz), rotation=Quaternion(x=qx, y=qy, z=qz,
                                                                                          w=qw))
        _stamp(ft, t.stamp_ns)
        log_ns = scene.start_ns if t.static else t.stamp_ns
        groups.setdefault((t.static, log_ns), []).append(ft)
    for (static, log_ns), items in sorted(groups.items(), key=lambda kv: (kv[0][1], not kv[0][0])):
        yield static, log_ns, FrameTransforms(transforms=items)


def _force(stamp_ns: int, f: Sequence[float], magnitude: float) -> JointStates:
    values = (float(f[0]), float(f[1]), float(f[2]), magnitude)
    msg = JointStates(joints=[JointState(name=n, effort=v) for n, v in zip(FORCE_NAMES, values, strict=True)])
    _stamp(msg, stamp_ns)
    return msg
