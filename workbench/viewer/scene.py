"""What a viewer export shows of one run, as plain data, and how it is coloured and labelled.

The app layer gathers a :class:`RunScene` from the store (every array in the gravity-aligned robot
frame, times in integer nanoseconds); the writers (:mod:`workbench.viewer.foxglove_mcap`,
:mod:`workbench.viewer.rerun_rrd`) only translate it, so an MCAP and a Rerun recording of a run show
the same points, boxes, arrows, labels and force samples.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Final

import numpy as np
import numpy.typing as npt

from workbench.decode import Transform

__all__ = [
    "GROUND_RGBA",
    "HIGHLIGHT_RGBA",
    "NORMAL_RGBA",
    "NO_FEATURES_RGBA",
    "VPP_RGBA",
    "CloudFrame",
    "ForceSeries",
    "ObstacleView",
    "PushMark",
    "RunScene",
    "obstacle_rgba",
    "point_colours",
    "point_obstacles",
]

Rgba = tuple[float, float, float, float]

VPP_RGBA: Final[Mapping[str, Rgba]] = {
    "S": (0.86, 0.20, 0.18, 1.0),   # static: not pushable without interaction
    "P": (0.95, 0.65, 0.10, 1.0),   # pushable candidate: the model decides
    "O": (0.20, 0.70, 0.30, 1.0),   # override: light enough to push anyway
}
"""Box colour of each VPP class (red S, amber P, green O); an unknown class is grey."""
HIGHLIGHT_RGBA: Final[Rgba] = (0.15, 0.55, 1.0, 1.0)
"""The target obstacle's outline and label colour."""
NORMAL_RGBA: Final[Rgba] = (0.1, 0.9, 0.9, 1.0)
"""The surface normal arrows' colour."""
GROUND_RGBA: Final[Rgba] = (0.55, 0.55, 0.55, 1.0)
NO_FEATURES_RGBA: Final[Rgba] = (0.80, 0.80, 0.80, 1.0)
"""Points of a frame without perception features (nothing tells ground from rocks)."""
_UNKNOWN_RGBA: Final[Rgba] = (0.6, 0.6, 0.6, 1.0)
_PALETTE: Final[tuple[Rgba, ...]] = (
    (0.89, 0.47, 0.76, 1.0), (0.09, 0.75, 0.81, 1.0), (0.74, 0.74, 0.13, 1.0), (0.55, 0.34, 0.29, 1.0),
    (0.58, 0.40, 0.74, 1.0), (1.00, 0.50, 0.05, 1.0), (0.17, 0.63, 0.17, 1.0), (0.84, 0.15, 0.16, 1.0),
)
_TARGET_POINT_RGBA: Final[Rgba] = HIGHLIGHT_RGBA
MARGIN_M: Final = 0.02
"""A point within this distance outside an obstacle's drawn box still counts as the obstacle's."""


@dataclass(frozen=True)
class ObstacleView:
    """One ``obstacles`` row as drawn: the box about the mean of the obstacle's points ``centre_m``
    with the bounding-box size ``size_m`` (the table keeps the mean and the size, not the corners),
    the surface normal under it (NaN when the ground around it was not fitted), the VPP features and,
    for the target when a model exists, the prediction of the latest model."""

    obstacle: int
    is_target: bool
    centre_m: tuple[float, float, float]
    size_m: tuple[float, float, float]
    normal: tuple[float, float, float]
    volume_m3: float
    theta_rad: float
    g: float
    vpp_class: str
    f_pred_n: float | None = None
    f_std_n: float | None = None
    p_pushable: float | None = None

    def label(self) -> str:
        """The text drawn above the box: class, volume, theta, g and the prediction when there is one."""
        lines = [f"{'TARGET ' if self.is_target else ''}#{self.obstacle} VPP {self.vpp_class}",
                 f"V {self.volume_m3 * 1e3:.2f} L  theta {_deg(self.theta_rad)}  g {_num(self.g, '.3f')}"]
        if self.f_pred_n is not None:
            std = f" ± {self.f_std_n:.1f}" if self.f_std_n is not None and math.isfinite(self.f_std_n) else ""
            lines.append(f"F {_num(self.f_pred_n, '.1f')}{std} N  P(push) {_num(self.p_pushable, '.2f')}")
        return "\n".join(lines)

    @property
    def base_m(self) -> tuple[float, float, float]:
        """Where the normal arrow starts: the centre of the box's bottom face."""
        cx, cy, cz = self.centre_m
        return (cx, cy, cz - self.size_m[2] / 2)

    @property
    def has_normal(self) -> bool:
        return all(math.isfinite(v) for v in self.normal) and any(v != 0 for v in self.normal)


def _deg(rad: float) -> str:
    return f"{math.degrees(rad):.0f}°" if math.isfinite(rad) else "n/a"


def _num(x: float | None, spec: str) -> str:
    return format(x, spec) if x is not None and math.isfinite(x) else "n/a"


@dataclass(frozen=True, eq=False)
class CloudFrame:
    """One stored frame: its stamp (ns), the cloud topic, the points (N, 3) float32 in the robot frame
    and the frame's obstacles (``has_features`` is False when perception never ran on the run)."""

    frame_index: int
    stamp_ns: int
    topic: str
    points_m: npt.NDArray[np.float32]
    obstacles: tuple[ObstacleView, ...] = ()
    has_features: bool = True


@dataclass(frozen=True, eq=False)
class ForceSeries:
    """A wrench topic's force samples: ``stamp_ns`` (n,) int64 and ``force_n`` (n, 3) in ``frame_id``."""

    topic: str
    frame_id: str
    stamp_ns: npt.NDArray[np.int64]
    force_n: npt.NDArray[np.float64]

    @property
    def magnitude_n(self) -> npt.NDArray[np.float64]:
        return np.asarray(np.linalg.norm(self.force_n, axis=1), dtype=np.float64)


@dataclass(frozen=True)
class PushMark:
    """A detected push (``push_events``): onset, peak and end (ns), the peak force and the guess."""

    topic: str
    event: int
    onset_ns: int
    peak_ns: int
    end_ns: int
    f_max_n: float
    outcome_guess: str

    def messages(self) -> tuple[tuple[int, str], ...]:
        """(stamp_ns, text) of the onset, the peak and the end."""
        head = f"push {self.event} on {self.topic}"
        return ((self.onset_ns, f"{head}: onset"),
                (self.peak_ns, f"{head}: peak f_max {self.f_max_n:.1f} N"),
                (self.end_ns, f"{head}: end (outcome guess {self.outcome_guess})"))


@dataclass(frozen=True, eq=False)
class RunScene:
    """Everything an export shows of one run; ``robot_frame`` is the frame of every point and box.

    ``transforms`` are the bag's tf (the stored ``tf`` rows); ``labels`` the run's current labels
    (unset fields left out); ``metadata`` what the export says about where it came from (run id, bag,
    feature config, model id)."""

    run_id: str
    name: str
    robot_frame: str
    start_ns: int
    frames: tuple[CloudFrame, ...]
    transforms: tuple[Transform, ...] = ()
    forces: tuple[ForceSeries, ...] = ()
    pushes: tuple[PushMark, ...] = ()
    labels: Mapping[str, str] = field(default_factory=dict)
    metadata: Mapping[str, str] = field(default_factory=dict)

    def cloud_topics(self) -> tuple[str, ...]:
        """Cloud topics, the one with the most frames first (it gets the plain channel names)."""
        counts: dict[str, int] = {}
        for f in self.frames:
            counts[f.topic] = counts.get(f.topic, 0) + 1
        return tuple(sorted(counts, key=lambda t: (-counts[t], t)))

    def label_text(self) -> str:
        """The labels as one line (``terrain=flat rock=rock3 ...``), or 'no labels'."""
        return " ".join(f"{k}={v}" for k, v in self.labels.items()) or "no labels"


def obstacle_rgba(ob: ObstacleView) -> Rgba:
    """The colour of an obstacle's box: its VPP class (grey when unknown)."""
    return VPP_RGBA.get(ob.vpp_class, _UNKNOWN_RGBA)


def point_obstacles(points_m: npt.ArrayLike, obstacles: Sequence[ObstacleView]) -> npt.NDArray[np.int32]:
    """The obstacle (N,) each point of ``points_m`` (N, 3) belongs to: the index of the obstacle whose
    drawn box (with :data:`MARGIN_M`) holds it, the target winning overlaps, else -1 (ground).

    The store keeps per-point labels only for a run's last target frame, so the drawn boxes decide;
    they are the boxes the viewer shows, so a point's colour and the box around it agree."""
    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    out = np.full(len(pts), -1, dtype=np.int32)
    for ob in sorted(obstacles, key=lambda o: o.is_target):  # the target last: it wins overlaps
        half = np.asarray(ob.size_m) / 2 + MARGIN_M
        inside = (np.abs(pts - np.asarray(ob.centre_m)) <= half).all(axis=1)
        out[inside] = ob.obstacle
    return out


def point_colours(frame: CloudFrame) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.uint8]]:
    """Each point's obstacle (:func:`point_obstacles`) and colour (N, 4) RGBA bytes: the target blue,
    another obstacle a colour of its own, ground grey, light grey without features."""
    owner = point_obstacles(frame.points_m, frame.obstacles)
    colours = np.empty((len(owner), 4), dtype=np.uint8)
    base = GROUND_RGBA if frame.has_features else NO_FEATURES_RGBA
    colours[:] = _bytes(base)
    for ob in frame.obstacles:
        rgba = _TARGET_POINT_RGBA if ob.is_target else _PALETTE[ob.obstacle % len(_PALETTE)]
        colours[owner == ob.obstacle] = _bytes(rgba)
    return owner, colours


def _bytes(rgba: Rgba) -> npt.NDArray[np.uint8]:
    out: npt.NDArray[np.uint8] = np.round(np.asarray(rgba) * 255).astype(np.uint8)
    return out
