"""The twin's scene built from a log: ground, rock, where it rests, and the frame the log is in.

Two sources:

- :func:`twin_from_truth`: a simulated run's ground truth sidecar (the rock's exact hull, mass and
  settled pose) on the campaign's height map: the self-consistency check;
- :func:`twin_from_cloud`: what the robot saw. The ground is the plane fitted to the ground points
  around the target rock (slope from its normal); the rock is the convex hull of the target
  obstacle's points together with their projection onto that plane (the unseen underside closed
  down to the ground), resting on the plane.

The twin's world frame is the frame the logged end-effector poses are in (``base_link``) for a
cloud twin, the simulator's world for a truth twin; :attr:`TwinSpec.world_from_base` maps one into
the other.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from scipy.spatial import ConvexHull, QhullError, cKDTree

from workbench.core import ReplayError, SimError
from workbench.replay.params import ReplayParams
from workbench.twin import (
    Ground,
    HeightFieldGround,
    HeightMap,
    PlaneGround,
    RockShape,
    from_mujoco_quat,
    hull_rock,
)

__all__ = [
    "MassSource",
    "TwinSource",
    "TwinSpec",
    "fit_local_plane",
    "rock_mass",
    "twin_from_cloud",
    "twin_from_truth",
]

FloatArray = npt.NDArray[np.float64]
TwinSource = Literal["truth", "cloud"]
MassSource = Literal["truth", "label", "size_class"]

_CLEARANCE_M = 0.002


@dataclass(frozen=True)
class TwinSpec:
    """A twin ready to build: ``ground``, ``rock`` (vertices about its centroid), the rock's pose
    (``position_m`` (3,), ``quat_xyzw`` (4,)) in the twin's world, the ground ``normal`` (3,) under
    the rock, ``slope_rad`` (inclination of that normal), ``world_from_base`` (4, 4) taking the logged
    poses' frame into the world, and where the mass came from."""

    source: TwinSource
    ground: Ground
    rock: RockShape
    position_m: FloatArray
    quat_xyzw: FloatArray
    normal: FloatArray
    slope_rad: float
    world_from_base: FloatArray
    mass_source: MassSource
    volume_m3: float


def _rot_z(yaw: float) -> FloatArray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _slope(normal: FloatArray) -> float:
    return float(np.arccos(np.clip(normal[2] / np.linalg.norm(normal), -1.0, 1.0)))


def twin_from_truth(truth: Mapping[str, Any], terrain: HeightMap, params: ReplayParams) -> TwinSpec:
    """The twin a simulated run's truth sidecar describes, on the run's ``terrain`` (mass scaled by
    ``params.mass_scale``)."""
    try:
        # The sidecar's vertices are in the simulated rock's body frame: keep them as they are
        # (re-centring them would move the rock within its body).
        verts = np.asarray(truth["rock_vertices_m"], dtype=np.float64)
        faces = np.asarray(truth["rock_faces"], dtype=np.int32)
        rock = RockShape(
            name=str(truth["rock"]),
            vertices_m=verts,
            faces=faces,
            mass_kg=float(truth["mass_kg"]) * params.mass_scale,
            volume_m3=float(truth["volume_m3"]),
        )
        position = np.asarray(truth["rock_position_m"], dtype=np.float64)
        quat = from_mujoco_quat(truth["rock_quat_wxyz"])  # the simulator's MuJoCo body quaternion
        gx, gy = (float(v) for v in truth["ground_gradient"])
        base = np.asarray(truth["base_stop_m"], dtype=np.float64)
        heading = float(truth["push_heading_rad"])
    except (KeyError, TypeError, ValueError, IndexError) as err:
        raise ReplayError(
            f"truth sidecar of run {truth.get('name', '?')!r} lacks what a twin needs ({err}); "
            "it must come from the simulator"
        ) from err
    normal = np.array([-gx, -gy, 1.0])
    normal /= np.linalg.norm(normal)
    world_from_base = np.eye(4)
    world_from_base[:3, :3] = _rot_z(heading)
    world_from_base[:3, 3] = base
    return TwinSpec(
        source="truth",
        ground=HeightFieldGround(terrain),
        rock=rock,
        position_m=position,
        quat_xyzw=quat,
        normal=normal,
        slope_rad=_slope(normal),
        world_from_base=world_from_base,
        mass_source="truth",
        volume_m3=rock.volume_m3,
    )


def fit_local_plane(points_m: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Least-squares plane of ``points_m`` (n, 3), refitted once without points beyond 3 robust
    sigmas. Returns (a point on it (3,), its upward unit normal (3,))."""
    pts = np.asarray(points_m, dtype=np.float64)
    if len(pts) < 3:
        raise ReplayError(f"a ground plane needs at least 3 points; got {len(pts)}")
    keep = np.ones(len(pts), dtype=bool)
    centre = pts.mean(axis=0)
    normal = np.array([0.0, 0.0, 1.0])
    for _ in range(2):
        sub = pts[keep]
        centre = sub.mean(axis=0)
        _, _, vt = np.linalg.svd(sub - centre, full_matrices=False)
        normal = vt[2] if vt[2, 2] >= 0 else -vt[2]
        resid = (pts - centre) @ normal
        mad = float(np.median(np.abs(resid - np.median(resid)))) * 1.4826
        new = np.abs(resid) <= max(3.0 * mad, 1e-3)
        if new.sum() < 3 or np.array_equal(new, keep):
            break
        keep = new
    return centre, normal / np.linalg.norm(normal)


def rock_mass(
    params: ReplayParams, volume_m3: float, label: str | None = None, truth_mass_kg: float | None = None
) -> tuple[float, MassSource]:
    """The twin rock's mass (before ``mass_scale``) and where it came from: a rock label known to
    ``params.rock_masses``, else the truth sidecar (when ``params.mass_from_truth``), else the size
    class of ``volume_m3``."""
    if label is not None and label in params.rock_masses:
        return float(params.rock_masses[label]), "label"
    if truth_mass_kg is not None and params.mass_from_truth:
        return float(truth_mass_kg), "truth"
    return params.mass_for_volume(volume_m3), "size_class"


def twin_from_cloud(
    points_m: npt.ArrayLike,
    labels: npt.ArrayLike,
    target: int,
    params: ReplayParams,
    *,
    label: str | None = None,
    truth_mass_kg: float | None = None,
) -> TwinSpec:
    """The twin one perceived frame describes.

    ``points_m`` (n, 3): the frame's points in the robot frame (the frame the end-effector poses are
    logged in); ``labels`` (n,): the per-point labels of :func:`workbench.features.compute_frame_features`
    (obstacle id >= 0, -1 ground); ``target``: the target obstacle's id. Raises :class:`ReplayError`
    when the rock or the ground around it has too few points.
    """
    pts = np.asarray(points_m, dtype=np.float64)
    lab = np.asarray(labels)
    rock_pts = pts[lab == target]
    if len(rock_pts) < params.min_rock_points:
        raise ReplayError(
            f"target obstacle {target} has {len(rock_pts)} points; a twin rock needs at least "
            f"{params.min_rock_points} ('replay.min_rock_points')"
        )
    centre = rock_pts.mean(axis=0)
    ground = pts[(lab == -1) & np.all(np.isfinite(pts), axis=1)]
    near = np.hypot(ground[:, 0] - centre[0], ground[:, 1] - centre[1]) <= params.ground_radius_m
    ground = ground[near]
    if len(ground) and params.ground_gap_m > 0:
        dist, _ = cKDTree(rock_pts).query(ground, k=1)
        ground = ground[dist > params.ground_gap_m]
    if len(ground) < params.min_ground_points:
        raise ReplayError(
            f"only {len(ground)} ground points within {params.ground_radius_m} m of the target "
            f"rock; a ground plane needs {params.min_ground_points} ('replay.min_ground_points')"
        )
    p0, normal = fit_local_plane(ground)
    height = (rock_pts - p0) @ normal
    rock_pts = rock_pts[height > -0.01]
    height = np.maximum((rock_pts - p0) @ normal, 0.0)
    closed = np.vstack([rock_pts, rock_pts - height[:, None] * normal])
    shift = closed.mean(axis=0)
    local = closed - shift
    try:
        first = int(ConvexHull(local).vertices[0])
    except (QhullError, ValueError) as err:
        raise ReplayError(f"the target rock's {len(rock_pts)} points span no volume ({err})") from err
    volume = float(ConvexHull(local).volume)
    mass, source = rock_mass(params, volume, label, truth_mass_kg)
    try:
        rock = hull_rock(f"rock_{target}", local, mass * params.mass_scale)
    except SimError as err:
        raise ReplayError(str(err)) from err
    centroid = shift + local[first] - rock.vertices_m[0]
    position = centroid + _CLEARANCE_M * normal
    return TwinSpec(
        source="cloud",
        ground=PlaneGround(
            point_m=(float(p0[0]), float(p0[1]), float(p0[2])),
            normal=(float(normal[0]), float(normal[1]), float(normal[2])),
        ),
        rock=rock,
        position_m=position,
        quat_xyzw=np.array([0.0, 0.0, 0.0, 1.0]),
        normal=normal,
        slope_rad=_slope(normal),
        world_from_base=np.eye(4),
        mass_source=source,
        volume_m3=rock.volume_m3,
    )
