"""One frame end to end: points in the robot frame in, obstacle features out.

Stages (each a public kernel of this package): crop -> voxel filter -> normals -> ground by normal
-> DBSCAN on the non-ground points -> per-cluster height refinement on the full-resolution points
-> robot-profile filter -> per obstacle: centroid, box, ellipsoid, surface, theta, slope, VPP ->
target selection.

Normals, ground and clusters are computed on the voxel cloud. Each obstacle's centroid and box use
its full-resolution points (a voxel centroid sits up to half a voxel inside the rock's outline,
which costs small rocks a large share of their volume); its ellipsoid is fitted to the means of its
own points per voxel (denoised, and bounded in number: the study also fitted voxel-filtered
points); its surface is made of the full-resolution ground points around it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from workbench.features.box import Box, bounding_box
from workbench.features.clusters import GROUND, cluster_obstacles, refine_by_height
from workbench.features.config import FeatureConfig
from workbench.features.ellipsoid import MIN_ELLIPSOID_POINTS, fit_ellipsoid
from workbench.features.ground import segment_ground
from workbench.features.normals import estimate_normals
from workbench.features.pointcloud import as_points, rigid_parts, voxel_downsample
from workbench.features.surface import mean_normal, plane_normal, robust_plane_normal, surface_normal_angles
from workbench.features.vpp import VppClass, select_target, vpp_class, vpp_score

__all__ = ["LABEL_GROUND", "LABEL_OUTSIDE", "LABEL_REJECTED", "FrameFeatures", "ObstacleFeatures",
           "compute_frame_features", "load_compiled_kernels"]

#: Per-point labels of :attr:`FrameFeatures.labels` besides obstacle ids (>= 0).
LABEL_GROUND = GROUND
LABEL_OUTSIDE = -2
LABEL_REJECTED = -3


@dataclass(frozen=True)
class ObstacleFeatures:
    """Features of one obstacle in one frame (robot frame, metres, radians).

    ``obstacle``: id in the frame, 0 for the nearest (horizontal distance from the robot origin).
    ``cx, cy, cz``: mean of its points; ``dx, dy, dz``: axis-aligned box size; ``volume_m3``:
    ``dx * dy * dz``. ``shape_rms``: the study's raw algebraic ellipsoid residual; ``shape_score``:
    the scale- and position-invariant one (see :mod:`workbench.features.ellipsoid`). ``n_points``:
    its points, ``n_surface``: surface points around it (0: the frame's ground normal stands in for
    the surface normal). ``nx, ny, nz``: surface normal (up); ``theta_rad``, ``slope_rad``: see
    :mod:`workbench.features.surface`. ``g``: VPP score in (0, 1), ``g_raw`` before the map,
    ``vpp_class``: ``"S"``, ``"P"`` or ``"O"``.
    """

    obstacle: int
    is_target: bool
    cx: float
    cy: float
    cz: float
    dx: float
    dy: float
    dz: float
    volume_m3: float
    shape_rms: float
    shape_score: float
    n_points: int
    n_surface: int
    nx: float
    ny: float
    nz: float
    theta_rad: float
    slope_rad: float
    g: float
    g_raw: float
    vpp_class: VppClass


@dataclass(frozen=True, eq=False)
class FrameFeatures:
    """Result of :func:`compute_frame_features`.

    ``labels`` int32 (N,), aligned with the input points: an obstacle id (>= 0),
    :data:`LABEL_GROUND` (-1: ground, including non-ground points DBSCAN left unclustered),
    :data:`LABEL_OUTSIDE` (-2: outside the crop or not finite) or :data:`LABEL_REJECTED` (-3: a cluster
    the robot profile filters out as too small or too large). ``ground_normal``: the frame's
    median normal. ``n_points_in``: input points; ``n_points_used``: after the crop; ``n_voxels``:
    after the voxel filter; ``n_rejected``: clusters filtered out; ``target``: id of the target
    obstacle or ``None``.
    """

    obstacles: tuple[ObstacleFeatures, ...]
    ground_normal: tuple[float, float, float]
    n_points_in: int
    n_points_used: int
    n_voxels: int
    n_rejected: int
    target: int | None
    labels: npt.NDArray[np.int32]


def _member_centroids(obj: npt.NDArray[np.float64], voxel: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
    """Mean of an obstacle's own points per voxel (the points themselves without a voxel filter or
    with fewer than 10 voxels)."""
    cells, inv = np.unique(voxel, return_inverse=True)
    if len(cells) == len(obj) or len(cells) < MIN_ELLIPSOID_POINTS:
        return obj
    counts = np.bincount(inv, minlength=len(cells)).astype(np.float64)
    return np.stack([np.bincount(inv, weights=obj[:, a], minlength=len(cells)) for a in range(3)],
                    axis=1) / counts[:, None]


def _surface_normal(cfg: FeatureConfig, surf_xyz: npt.NDArray[np.float64],
                    surf_normals: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    sc = cfg.surface
    if len(surf_xyz) < sc.min_points:
        return np.full(3, np.nan)
    if sc.normal == "robust":
        return robust_plane_normal(surf_xyz, min_points=sc.min_points, min_spread_m=sc.min_spread_m,
                                   inlier_m=sc.inlier_m)
    if sc.min_spread_m > 0:
        q = surf_xyz - surf_xyz.mean(axis=0)
        if float(np.sqrt(max(np.linalg.eigvalsh(q.T @ q / len(q))[1], 0.0))) < sc.min_spread_m:
            return np.full(3, np.nan)
    if sc.normal == "plane":
        return plane_normal(surf_xyz)
    return mean_normal(surf_normals)


def _surface(cfg: FeatureConfig, used: npt.NDArray[np.float64], candidate: npt.NDArray[np.bool_], box: Box
             ) -> tuple[npt.NDArray[np.int64], float]:
    """Indices into ``used`` of the surface around ``box``: the ``candidate`` points (ground) in the
    footprint scaled by ``surface.scale`` (selected as :func:`~workbench.features.surface.surface_points`
    does), grown by 1.25 times a step up to ``surface.max_scale`` while it holds fewer than
    ``surface.min_points`` points (see :class:`~workbench.features.config.SurfaceConfig`)."""
    from workbench.features import _compiled

    sc = cfg.surface
    scale = sc.scale
    while True:
        big = box.scaled(scale)
        idx = _compiled.surface_indices(used, candidate, np.array(big.min_m), np.array(big.max_m))
        if len(idx) >= sc.min_points or scale >= sc.max_scale:
            return idx, scale
        scale = min(scale * 1.25, sc.max_scale)


def compute_frame_features(xyz: npt.ArrayLike, config: FeatureConfig | None = None, *,
                           sensor_origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
                           transform: npt.ArrayLike | None = None) -> FrameFeatures:
    """Perception features of one frame.

    ``xyz`` (N, 3) float32 or float64: points in the gravity-aligned robot frame (x forward, y left,
    z up, metres); non-finite points are ignored. ``sensor_origin``: the sensor's position in that
    frame (used when normals are oriented towards the sensor). ``transform``: a 4 x 4 rigid transform
    taking ``xyz`` from the cloud's own frame into the robot frame, applied as
    :func:`~workbench.features.pointcloud.rigid_transform` would (in float64) but in the crop's pass,
    without a transformed copy of the whole cloud: hand a decoded cloud over as it is. Deterministic;
    the result does not depend on the order of the points beyond floating-point rounding.
    """
    from workbench.features import _compiled

    cfg = config or FeatureConfig()
    c = cfg.crop
    lo = np.array([c.x_min_m, c.y_min_m, c.z_min_m])
    hi = np.array([c.x_max_m, c.y_max_m, c.z_max_m])
    # crop_points' box, with the kept indices and points in one pass
    if transform is None:
        pts = np.ascontiguousarray(as_points(xyz))
        kept_idx, used = _compiled.crop_take(pts, lo, hi)
    else:
        raw = np.asarray(xyz)
        floats = raw.dtype in (np.float32, np.float64) and raw.ndim == 2 and raw.shape[1] == 3
        pts = np.ascontiguousarray(raw if floats else as_points(raw))  # no float64 copy of float32
        rot, trans = rigid_parts(transform)
        kept_idx, used = _compiled.crop_take_moved(pts, rot, trans, lo, hi)
    n_in = len(pts)

    if cfg.voxel_m > 0:
        grid = voxel_downsample(used, cfg.voxel_m)
        work, inverse, cell_m = grid.centroids, grid.inverse, cfg.voxel_m
    else:
        work, inverse, cell_m = used, np.arange(len(used)), cfg.normals.cell_m
    nc = cfg.normals
    normals = estimate_normals(work, k=nc.k, radius_m=nc.radius_m, method=nc.method, cell_m=cell_m,
                               orient=nc.orient, sensor_origin=sensor_origin)
    seg = segment_ground(normals, cfg.ground.cos_threshold)
    g_normal = seg.ground_normal
    work_labels = cluster_obstacles(work, seg.is_ground, eps_m=cfg.cluster.eps_m,
                                    min_points=cfg.cluster.min_points)
    labels = _compiled.expand_labels(work_labels, inverse)
    if cfg.ground.refine:
        labels = refine_by_height(used, labels, height_m=cfg.ground.refine_height_m,
                                  ring_m=cfg.ground.ring_m, margin_m=cell_m, ground_normal=g_normal)
    # per cluster: members, box, robot filter
    candidates: list[tuple[float, float, float, npt.NDArray[np.int64], Box]] = []
    n_rejected = 0
    order, bounds = _compiled.group_by_label(labels)  # members by cluster id, ascending
    for s, e in itertools.pairwise(bounds.tolist()):
        if s == e:
            continue
        members = order[s:e]
        obj = used[members]
        box = bounding_box(obj)
        if not cfg.robot.admits(box.size_m):
            labels[members] = LABEL_REJECTED
            n_rejected += 1
            continue
        mean = obj.mean(axis=0)
        candidates.append((float(math.hypot(mean[0], mean[1])), float(mean[0]), float(mean[1]), members, box))
    candidates.sort(key=lambda t: t[:3])

    # surface candidates: ground by the final labels and by the normal test
    candidate = (_compiled.ground_candidates(labels, seg.is_ground, inverse, GROUND) if candidates
                 else np.zeros(0, dtype=bool))
    means = np.array([used[m].mean(axis=0) for *_, m, _ in candidates]).reshape(-1, 3)
    target = select_target(means, corridor_width_m=cfg.target.corridor_width_m,
                           max_range_m=cfg.target.max_range_m)
    obstacles = []
    final_of = np.full(len(bounds), LABEL_GROUND, dtype=np.int64)  # cluster id -> obstacle id
    for oid, (*_, members, box) in enumerate(candidates):
        final_of[labels[members[0]]] = oid
        obj = used[members]
        mean = means[oid]
        ell = fit_ellipsoid(_member_centroids(obj, inverse[members]))
        surf_idx, _ = _surface(cfg, used, candidate, box)
        n_surface = len(surf_idx)
        normal = _surface_normal(cfg, used[surf_idx], normals[inverse[surf_idx]])
        if n_surface == 0 or not np.isfinite(normal).all():
            normal, n_surface = g_normal, 0
        angles = surface_normal_angles(normal, mean, reference=cfg.surface.theta_reference)
        shape = ell.score if cfg.vpp.shape_feature == "shape_score" else ell.rms
        g_raw, g = vpp_score(box.volume_m3 * cfg.vpp.volume_scale, shape * cfg.vpp.shape_scale,
                             angles.theta_rad, cfg.delta)
        dx, dy, dz = box.size_m
        obstacles.append(ObstacleFeatures(
            obstacle=oid, is_target=oid == target, cx=float(mean[0]), cy=float(mean[1]),
            cz=float(mean[2]), dx=dx, dy=dy, dz=dz, volume_m3=box.volume_m3, shape_rms=ell.rms,
            shape_score=ell.score, n_points=len(members), n_surface=n_surface, nx=angles.normal[0],
            ny=angles.normal[1], nz=angles.normal[2], theta_rad=angles.theta_rad,
            slope_rad=angles.slope_rad, g=g, g_raw=g_raw,
            vpp_class=vpp_class(g, cfg.vpp.t_low, cfg.vpp.t_high)))
    labels_out = _compiled.scatter_labels(n_in, LABEL_OUTSIDE, kept_idx, labels, final_of)
    return FrameFeatures(obstacles=tuple(obstacles), ground_normal=(float(g_normal[0]), float(g_normal[1]),
                                                                    float(g_normal[2])),
                         n_points_in=n_in, n_points_used=len(used), n_voxels=len(work),
                         n_rejected=n_rejected, target=target, labels=labels_out)


def load_compiled_kernels() -> None:
    """Load every compiled (numba) loop the kernels use, once per process.

    Loops compile on first use and are cached on disk (next to the package, or in numba's user cache
    directory when the package is read-only, or in ``NUMBA_CACHE_DIR``); each process then loads them
    once, on its first frame. Call this before forking frame workers so they inherit the loaded code
    instead of each loading it again; later calls return at once. The first call in a process with
    an empty cache compiles everything (15 to 20 s); with a warm cache it takes some 0.5 s
    (numba's import and start-up included).
    """
    from workbench.features import _compiled

    _compiled.warm_up()
