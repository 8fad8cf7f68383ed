"""A run as a Rerun recording (``.rrd``) of the same content as the MCAP export.

``rerun-sdk`` is an optional extra (``pip install workbench[rerun]``; ``scripts/setup.sh`` installs
it) imported only here, only when asked for. Everything is on one timestamp timeline ``stamp``
(the bag's integer nanoseconds), in the robot frame under ``world/``:

``world/cloud``  ``Points3D`` per stored frame, coloured by obstacle (``class_ids`` = obstacle index,
    -1 ground stored as none), the first cloud topic (others under ``world/cloud/<topic>``);
``world/obstacles``  ``Boxes3D`` per stored frame (centres, half sizes, VPP class colours, the text
    labels), ``world/obstacles/normals`` the surface normals as ``Arrows3D`` and
    ``world/obstacles/target`` the target's box again, highlighted;
``tf/<parent>/<child>``  ``Transform3D`` of every tf row (named ``parent_frame``/``child_frame``);
``force/fx``, ``force/fy``, ``force/fz``, ``force/f_abs``  ``Scalars`` (N), one row per sample;
``events``, ``labels``  ``TextLog`` of the push events and the run's labels.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from workbench.core import ViewerError, WorkbenchError, require
from workbench.viewer.scene import (
    HIGHLIGHT_RGBA,
    NORMAL_RGBA,
    CloudFrame,
    RunScene,
    obstacle_rgba,
    point_colours,
)

__all__ = ["ENTITIES", "TIMELINE", "load_rerun", "write_rrd"]

TIMELINE: Final = "stamp"
"""The recording's timeline: the bag's stamps as timestamps (integer ns)."""
ENTITIES: Final = {"cloud": "world/cloud", "obstacles": "world/obstacles",
                   "normals": "world/obstacles/normals", "target": "world/obstacles/target", "force": "force",
                   "events": "events", "labels": "labels", "tf": "tf"}
"""The entity path of each kind of content."""


def load_rerun() -> Any:
    """The ``rerun`` module; a :class:`ViewerError` saying how to install it when it is missing."""
    try:
        return require("rerun", "export-mcap --format rrd")
    except WorkbenchError as err:
        raise ViewerError("--format rrd needs rerun-sdk, which is not installed: install the 'rerun' extra "
                          "(pip install 'workbench[rerun]'; scripts/setup.sh installs it) or export an MCAP"
                          ) from err


def write_rrd(scene: RunScene, path: Path) -> Path:
    """Write ``scene`` to the Rerun recording ``path`` and return the path."""
    rr = load_rerun()
    rec = rr.RecordingStream("workbench", recording_id=scene.run_id, send_properties=False)
    rec.set_log_time_enabled(False)  # the bag's stamps are the only clock: the same run, the same data
    rec.set_log_tick_enabled(False)
    rec.save(str(path))
    rec.send_recording_name(scene.name)
    _at(rec, scene.start_ns)
    rec.log(ENTITIES["labels"], rr.TextLog(f"labels: {scene.label_text()}", level="INFO"))
    topics = scene.cloud_topics()
    for frame in scene.frames:
        _log_frame(rr, rec, frame, "" if frame.topic == topics[0] else _suffix(frame.topic))
    for t in scene.transforms:
        _at(rec, scene.start_ns if t.static else t.stamp_ns)
        entity = "/".join((ENTITIES["tf"], rr.escape_entity_path_part(t.parent_frame),
                           rr.escape_entity_path_part(t.child_frame)))
        rec.log(entity, rr.Transform3D(translation=t.translation_m,
                                       quaternion=rr.Quaternion(xyzw=t.rotation_xyzw),
                                       parent_frame=t.parent_frame, child_frame=t.child_frame))
    for i, series in enumerate(scene.forces):
        base = ENTITIES["force"] + ("" if i == 0 else _suffix(series.topic))
        times = rr.TimeColumn(TIMELINE, timestamp=series.stamp_ns.astype("datetime64[ns]"))
        values = (*(series.force_n[:, k] for k in range(3)), series.magnitude_n)
        for name, column in zip(("fx", "fy", "fz", "f_abs"), values, strict=True):
            rec.send_columns(f"{base}/{name}", indexes=[times], columns=rr.Scalars.columns(scalars=column))
    for push in scene.pushes:
        for t_ns, text in push.messages():
            _at(rec, t_ns)
            rec.log(ENTITIES["events"], rr.TextLog(text, level="INFO"))
    rec.flush()
    rec.disconnect()
    return path


def _suffix(topic: str) -> str:
    return "/" + "/".join(p for p in topic.split("/") if p)


def _at(rec: Any, stamp_ns: int) -> None:
    rec.set_time(TIMELINE, timestamp=np.datetime64(int(stamp_ns), "ns"))


def _rgba32(rgba: npt.ArrayLike) -> npt.NDArray[np.uint8]:
    return np.round(np.asarray(rgba, dtype=np.float64) * 255).astype(np.uint8)


def _log_frame(rr: Any, rec: Any, frame: CloudFrame, suffix: str) -> None:
    _at(rec, frame.stamp_ns)
    owner, colours = point_colours(frame)
    rec.log(ENTITIES["cloud"] + suffix, rr.Points3D(frame.points_m, colors=colours, radii=0.01,
                                                    class_ids=np.where(owner < 0, 0, owner + 1)))
    obs = frame.obstacles
    centres = np.array([o.centre_m for o in obs], dtype=np.float64).reshape(-1, 3)
    half = np.array([o.size_m for o in obs], dtype=np.float64).reshape(-1, 3) / 2
    rec.log(ENTITIES["obstacles"] + suffix, rr.Boxes3D(
        centers=centres, half_sizes=half, colors=_rgba32([obstacle_rgba(o) for o in obs]).reshape(-1, 4),
        labels=[o.label() for o in obs], fill_mode=rr.components.FillMode.TransparentFillMajorWireframe))
    normals = [o for o in obs if o.has_normal]
    rec.log(ENTITIES["normals"] + suffix, rr.Arrows3D(
        origins=np.array([o.base_m for o in normals], dtype=np.float64).reshape(-1, 3),
        vectors=np.array([o.normal for o in normals], dtype=np.float64).reshape(-1, 3) * 0.25,
        colors=_rgba32(NORMAL_RGBA)))
    target = [o for o in obs if o.is_target]
    rec.log(ENTITIES["target"] + suffix, rr.Boxes3D(
        centers=np.array([o.centre_m for o in target], dtype=np.float64).reshape(-1, 3),
        half_sizes=np.array([o.size_m for o in target], dtype=np.float64).reshape(-1, 3) / 2,
        colors=_rgba32(HIGHLIGHT_RGBA), radii=0.006))
