"""Visual pre-classification: the likelihood score g, its class, and the target obstacle.

``g_raw = delta / (V * E) * (1 - theta / pi)`` with V the box volume (m^3), E the shape residual
and theta the approach angle; ``g = g_raw / (1 + g_raw)`` maps it monotonically onto (0, 1) (the study's
``1 / (1 + exp(-ln g_raw))`` is the same map). Classes: S (static) when g <= t_low, O (override)
when g >= t_high, P (pushable) between.

Units: g_raw must be dimensionless, so ``delta`` carries the units of ``V * E``. With the invariant
shape score (dimensionless) delta is a volume in m^3: the box volume of a rock with E = 1 that scores
g_raw = 1/2 on flat ground (theta = pi/2). The default delta comes from the robot profile (the box
volume its arm can just push, see :class:`~workbench.features.robot.RobotProfile`).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
import numpy.typing as npt

from workbench.core.errors import FeatureError

__all__ = ["VppClass", "select_target", "vpp_class", "vpp_score"]

VppClass = Literal["S", "P", "O"]


def vpp_score(volume_m3: float, shape: float, theta_rad: float, delta: float) -> tuple[float, float]:
    """``(g_raw, g)`` for one obstacle (see the module docstring). A zero volume or shape gives
    ``g_raw = inf, g = 1``; NaN inputs give NaN."""
    values = (volume_m3, shape, theta_rad, delta)
    if any(math.isnan(v) for v in values):
        return math.nan, math.nan
    if volume_m3 < 0 or shape < 0 or delta < 0:
        raise FeatureError(f"vpp_score needs non-negative volume, shape and delta; got {values}")
    factor = 1.0 - theta_rad / math.pi
    denom = volume_m3 * shape
    if denom == 0:
        return (math.inf, 1.0) if factor > 0 else (math.nan, math.nan)
    g_raw = delta / denom * factor
    return g_raw, g_raw / (1.0 + g_raw)


def vpp_class(g: float, t_low: float = 0.3, t_high: float = 0.8) -> VppClass:
    """``"S"`` when ``g <= t_low``, ``"O"`` when ``g >= t_high``, else ``"P"``. NaN counts as S (no
    evidence that the obstacle can be pushed)."""
    if math.isnan(g) or g <= t_low:
        return "S"
    if g >= t_high:
        return "O"
    return "P"


def select_target(centroids_m: npt.ArrayLike, *, corridor_width_m: float, max_range_m: float,
                  robot_m: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> int | None:
    """Index of the obstacle the arm is about to push: the nearest (horizontal distance from
    ``robot_m``) whose centroid (M, 3) lies ahead (x > 0) inside the corridor ``|y| <= width / 2``
    within ``max_range_m``; ``None`` when no obstacle qualifies. Ties go to the lower index."""
    c = np.asarray(centroids_m, dtype=np.float64).reshape(-1, 3) - np.asarray(robot_m, dtype=np.float64)
    if len(c) == 0:
        return None
    dist = np.hypot(c[:, 0], c[:, 1])
    ok = (c[:, 0] > 0) & (np.abs(c[:, 1]) <= corridor_width_m / 2) & (dist <= max_range_m)
    if not ok.any():
        return None
    cand = np.flatnonzero(ok)
    return int(cand[np.argmin(dist[cand])])
