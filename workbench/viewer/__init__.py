"""viewer: a run's perception, force and events written for the viewers roboticists use.

A :class:`RunScene` (plain data the app gathers from the store, in the gravity-aligned robot frame,
integer nanoseconds) becomes an MCAP file of Foxglove's well-known schemas (:func:`write_mcap`) or a
Rerun recording (:func:`write_rrd`, with the optional ``rerun`` extra), and the shipped Foxglove
layout is written beside them (:func:`write_layout`)::

    write_mcap(scene, out / "sim_flat_rock1_run001.mcap")
    write_layout(out, scene.robot_frame)
"""

from workbench.viewer.foxglove_mcap import CHANNELS, FORCE_NAMES, channel_name, write_mcap
from workbench.viewer.layout import LAYOUT_FILE, layout_document, write_layout
from workbench.viewer.rerun_rrd import ENTITIES, TIMELINE, load_rerun, write_rrd
from workbench.viewer.scene import (
    GROUND_RGBA,
    HIGHLIGHT_RGBA,
    NO_FEATURES_RGBA,
    NORMAL_RGBA,
    VPP_RGBA,
    CloudFrame,
    ForceSeries,
    ObstacleView,
    PushMark,
    RunScene,
    obstacle_rgba,
    point_colours,
    point_obstacles,
)

__all__ = [
    "CHANNELS",
    "ENTITIES",
    "FORCE_NAMES",
    "GROUND_RGBA",
    "HIGHLIGHT_RGBA",
    "LAYOUT_FILE",
    "NORMAL_RGBA",
    "NO_FEATURES_RGBA",
    "TIMELINE",
    "VPP_RGBA",
    "CloudFrame",
    "ForceSeries",
    "ObstacleView",
    "PushMark",
    "RunScene",
    "channel_name",
    "layout_document",
    "load_rerun",
    "obstacle_rgba",
    "point_colours",
    "point_obstacles",
    "write_layout",
    "write_mcap",
    "write_rrd",
]
