"""The simulated stereo depth camera: one ray per pixel with ``mujoco.mj_multiRay``.

Clouds are organised (height x width) in the ROS optical frame (x right, y down, z forward; not the
MuJoCo camera frame, which looks along -z with y up). Ray vectors ((u + 0.5 - W/2) / fx,
(v + 0.5 - H/2) / fy, 1) make the returned distance the z-depth. Stereo depth noise:
sigma_z = z^2 sigma_d / (f b). Pixels without a hit, or beyond the range, are NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from workbench.sim.config import CameraConfig
from workbench.twin import PushTwin

__all__ = ["CloudFrame", "depth_sigma_m", "optical_rotation", "pixel_rays", "render_cloud"]

FloatArray = npt.NDArray[np.float64]

_LIGHT = np.array([0.35, 0.25, 1.0]) / np.linalg.norm([0.35, 0.25, 1.0])
_ROCK_RGB = np.array([118.0, 106.0, 98.0])
_GROUND_RGB = np.array([186.0, 160.0, 124.0])


@dataclass(frozen=True)
class CloudFrame:
    """One organised cloud: ``xyz_m`` float32 (H, W, 3) in the optical frame (NaN where no return),
    ``rgb`` uint8 (H, W, 3), ``depth_clean_m`` float32 (H, W) noise-free z-depth (NaN where no
    return; kept in memory for checks, not written), ``stamp_ns`` capture time."""

    stamp_ns: int
    xyz_m: npt.NDArray[np.float32]
    rgb: npt.NDArray[np.uint8]
    depth_clean_m: npt.NDArray[np.float32]


def optical_rotation(pitch_down_rad: float) -> FloatArray:
    """Rotation (3, 3) from the optical frame to a gravity-aligned base frame (x forward, y left,
    z up), for a camera looking forward and pitched down by ``pitch_down_rad``."""
    c, s = np.cos(pitch_down_rad), np.sin(pitch_down_rad)
    z_opt = np.array([c, 0.0, -s])
    x_opt = np.array([0.0, -1.0, 0.0])
    y_opt = np.cross(z_opt, x_opt)
    return np.column_stack([x_opt, y_opt, z_opt])


def pixel_rays(cfg: CameraConfig) -> FloatArray:
    """Ray vectors (H * W, 3) in the optical frame, row-major (v then u), z component 1."""
    u = (np.arange(cfg.width) + 0.5 - cfg.width / 2.0) / cfg.fx_px
    v = (np.arange(cfg.height) + 0.5 - cfg.height / 2.0) / cfg.fy_px
    uu, vv = np.meshgrid(u, v)
    return np.column_stack([uu.ravel(), vv.ravel(), np.ones(uu.size)])


def depth_sigma_m(depth_m: npt.ArrayLike, cfg: CameraConfig) -> FloatArray:
    """Stereo depth noise sigma_z = z^2 sigma_d / (f b) in metres."""
    z = np.asarray(depth_m, dtype=np.float64)
    return np.asarray(z * z * cfg.disparity_noise_px / (cfg.fx_px * cfg.baseline_m), dtype=np.float64)


def render_cloud(twin: PushTwin, origin_m: npt.ArrayLike, rotation_world_optical: npt.ArrayLike,
                 cfg: CameraConfig, rng: np.random.Generator, stamp_ns: int,
                 rays_optical: FloatArray | None = None) -> CloudFrame:
    """Cast the camera's rays from ``origin_m`` (world) with the optical frame's orientation
    ``rotation_world_optical`` (3, 3) and return the noisy organised cloud."""
    rays = pixel_rays(cfg) if rays_optical is None else rays_optical
    rot = np.asarray(rotation_world_optical, dtype=np.float64)
    dist, geom, normal = twin.cast_rays(origin_m, rays @ rot.T, cutoff_m=cfg.max_range_m * 2.0)
    hit = np.isfinite(dist) & (dist <= cfg.max_range_m)
    z_clean = np.where(hit, dist, np.nan)
    noise = rng.standard_normal(z_clean.shape) * depth_sigma_m(np.nan_to_num(z_clean), cfg)
    z = z_clean + noise
    xyz = rays * z[:, None]
    shade = 0.55 + 0.45 * np.clip(normal @ _LIGHT, 0.0, 1.0)
    base = np.where((geom == twin.rock_geom_id)[:, None], _ROCK_RGB, _GROUND_RGB)
    rgb = base * shade[:, None] + rng.normal(scale=4.0, size=base.shape)
    rgb = np.where(hit[:, None], np.clip(np.rint(rgb), 0, 255), 0).astype(np.uint8)
    h, w = cfg.height, cfg.width
    return CloudFrame(stamp_ns=int(stamp_ns), xyz_m=xyz.reshape(h, w, 3).astype(np.float32),
                      rgb=rgb.reshape(h, w, 3), depth_clean_m=z_clean.reshape(h, w).astype(np.float32))
