"""The surface around an obstacle and its angles: theta (approach against the surface) and slope.

theta is the angle between the displacement from the robot to the obstacle and the surface's mean
normal (pointing up). On flat ground it is pi/2; ground rising away from the robot (uphill) tilts
the normal towards the robot and makes theta larger, downhill smaller: theta = pi/2 + the slope
along the approach direction. slope is the angle between that normal and gravity's up, whatever the
direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from workbench.core.errors import FeatureError
from workbench.features.box import Box
from workbench.features.normals import smallest_eigenvectors
from workbench.features.pointcloud import as_points

__all__ = ["SurfaceAngles", "ThetaReference", "mean_normal", "plane_normal", "robust_plane_normal",
           "surface_normal_angles", "surface_points"]

ThetaReference = Literal["horizontal", "displacement", "forward"]


@dataclass(frozen=True)
class SurfaceAngles:
    """``theta_rad`` in [0, pi], ``slope_rad`` in [0, pi/2], ``normal`` the unit up-pointing surface
    normal used (robot frame)."""

    theta_rad: float
    slope_rad: float
    normal: tuple[float, float, float]


def surface_points(xyz: npt.ArrayLike, box: Box, scale: float = 1.5) -> npt.NDArray[np.bool_]:
    """Mask (N,) of the points of ``xyz`` (N, 3; ground points) that lie inside the x-y footprint of
    ``box`` scaled by ``scale`` about its centre and not below the scaled box's floor."""
    pts = as_points(xyz)
    big = box.scaled(scale)
    x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
    inside: npt.NDArray[np.bool_] = ((x >= big.min_m[0]) & (x <= big.max_m[0]) & (y >= big.min_m[1])
                                     & (y <= big.max_m[1]) & (z >= big.min_m[2]))
    return inside


def _up(n: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    norm = float(np.linalg.norm(n))
    if not norm > 0 or not math.isfinite(norm):
        return np.full(3, np.nan)
    n = n / norm
    return -n if n[2] < 0 else n


def mean_normal(normals: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Mean (3,) of unit ``normals`` (M, 3) flipped to point up, normalised; NaN when none is valid."""
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    n = n[np.isfinite(n).all(axis=1)]
    if len(n) == 0:
        return np.full(3, np.nan)
    n = np.where(n[:, 2:3] < 0, -n, n)
    return _up(n.mean(axis=0))


def plane_normal(xyz: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Up-pointing normal (3,) of the least-squares plane through ``xyz`` (M >= 3, 3); NaN if fewer."""
    pts = as_points(xyz)
    if len(pts) < 3:
        return np.full(3, np.nan)
    q = pts - pts.mean(axis=0)
    cov = (q.T @ q / len(q))[None]
    return _up(smallest_eigenvectors(cov)[0])


def robust_plane_normal(xyz: npt.ArrayLike, *, min_points: int = 3, min_spread_m: float = 0.0,
                        inlier_m: float = 0.02, keep: float = 0.75, steps: int = 4
                        ) -> npt.NDArray[np.float64]:
    """Up-pointing normal (3,) of the least-squares plane through the inliers of ``xyz`` (M, 3); NaN
    when the points cannot carry a plane.

    Ground-labelled points that are not ground (the flat top of a small rock, a pebble) lean a plain
    least-squares plane over by tens of degrees on a small surface. So the plane is first fitted by
    least trimmed squares (``steps`` concentration steps, each refitting the ``keep`` share of points
    closest to the previous plane), then refitted on every point within ``max(inlier_m, 3 * 1.4826 *
    MAD)`` of it (MAD: median absolute residual of the trimmed fit, so noise widens the band). NaN
    when fewer than ``min_points`` points are left, or when they span less than ``min_spread_m``
    (standard deviation) along their second principal axis: a thin strip of ground points (the front
    edge of a rock seen from afar) does not fix the tilt across it.
    """
    from workbench.features import _compiled

    pts = np.ascontiguousarray(as_points(xyz))
    if len(pts) < max(3, min_points):
        return np.full(3, np.nan)
    if not np.isfinite(pts).all():
        raise FeatureError("robust_plane_normal needs finite points")
    h = max(3, math.ceil(keep * len(pts)))
    normal, mid, status = _compiled.robust_plane(pts, h, steps, inlier_m, min_points)
    if status == 2:  # no unique smallest direction somewhere on the way: LAPACK's choice decides
        return _robust_plane_normal_numpy(pts, min_points=min_points, min_spread_m=min_spread_m,
                                          inlier_m=inlier_m, keep=keep, steps=steps)
    if status == 1 or float(np.sqrt(max(mid, 0.0))) < min_spread_m:
        return np.full(3, np.nan)
    return _up(normal)


def _robust_plane_normal_numpy(pts: npt.NDArray[np.float64], *, min_points: int, min_spread_m: float,
                               inlier_m: float, keep: float, steps: int) -> npt.NDArray[np.float64]:
    """:func:`robust_plane_normal` with LAPACK's eigen solver (the formulation the compiled fit
    follows; used where a covariance has no unique smallest direction)."""

    def fit(sel: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64],
                                                    npt.NDArray[np.float64]]:
        centre = sel.mean(axis=0)
        q = sel - centre
        evals, evecs = np.linalg.eigh(q.T @ q / len(q))
        return centre, evecs[:, 0], evals

    centre, normal, _ = fit(pts)
    h = max(3, math.ceil(keep * len(pts)))
    chosen: npt.NDArray[np.int64] | None = None
    for _ in range(steps):
        resid = np.abs((pts - centre) @ normal)
        idx = np.sort(np.argpartition(resid, h - 1)[:h]) if h < len(pts) else np.arange(len(pts))
        if chosen is not None and np.array_equal(idx, chosen):
            break
        chosen = idx
        centre, normal, _ = fit(pts[idx])
    resid = np.abs((pts - centre) @ normal)
    band = max(inlier_m, 3.0 * 1.4826 * float(np.median(resid[chosen]) if chosen is not None else 0.0))
    inliers = pts[resid <= band]
    if len(inliers) < max(3, min_points):
        return np.full(3, np.nan)
    _, normal, evals = fit(inliers)
    if float(np.sqrt(max(float(evals[1]), 0.0))) < min_spread_m:
        return np.full(3, np.nan)
    return _up(normal)


def surface_normal_angles(normal: npt.ArrayLike, obstacle_m: npt.ArrayLike, *,
                          reference: ThetaReference = "horizontal",
                          robot_m: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> SurfaceAngles:
    """theta and slope of the surface with up-pointing unit ``normal`` (3,) under an obstacle whose
    mean point is ``obstacle_m`` (3,), seen from the robot origin ``robot_m``.

    ``reference`` picks the approach direction theta is measured against: ``"horizontal"`` the
    displacement robot -> obstacle with its vertical part dropped (so the robot frame's height above
    the ground does not leak into theta, and flat ground gives exactly pi/2); ``"displacement"``
    the full 3-D displacement; ``"forward"`` the robot's x axis (the study's published code).
    Pass a (M, 3) array of normals to use their mean.
    """
    n = np.asarray(normal, dtype=np.float64)
    n = mean_normal(n) if n.ndim == 2 else _up(n.reshape(3))
    if reference == "forward":
        d = np.array([1.0, 0.0, 0.0])
    elif reference in ("horizontal", "displacement"):
        d = np.asarray(obstacle_m, dtype=np.float64).reshape(3) - np.asarray(robot_m, dtype=np.float64)
        if reference == "horizontal":
            d[2] = 0.0
    else:
        raise FeatureError(f"unknown theta reference {reference!r}; use 'horizontal', 'displacement' "
                           "or 'forward'")
    dn = float(np.linalg.norm(d))
    if not np.isfinite(n).all() or dn == 0:
        return SurfaceAngles(math.nan, math.nan, (math.nan, math.nan, math.nan))
    theta = math.acos(max(-1.0, min(1.0, float(d @ n) / dn)))
    slope = math.acos(max(-1.0, min(1.0, float(n[2]))))
    return SurfaceAngles(theta, slope, (float(n[0]), float(n[1]), float(n[2])))
