"""Synthetic stereo-camera scenes with known answers, for the perception tests.

A scene is a ground plane (optionally with gentle bumps) at a known slope and a few rocks of known
size and shape (boxes, ellipsoids, irregular convex hulls) resting on it. One pinhole camera on the
robot's head casts a ray per pixel; the nearest hit wins, so every rock's far side is occluded.
Depth noise grows with the square of the distance like a stereo camera's:
``sigma_z = z**2 * 0.08 / (640 * 0.05)`` (0.08 px sub-pixel disparity error, 640 px focal length,
5 cm baseline), applied along each ray.

Everything is in the gravity-aligned robot frame (x forward, y left, z up). The ground passes
``ground_height_m`` below the robot origin; ``slope_deg > 0`` means the ground rises away from the
robot along ``slope_azimuth_deg`` (0 = forward): uphill. Negative slopes are downhill.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt
from scipy.spatial import ConvexHull

RockKind = Literal["box", "ellipsoid", "hull"]

#: Depth noise of the synthetic stereo camera: sigma_z = DEPTH_NOISE_PER_M2 * z**2 (metres).
DEPTH_NOISE_PER_M2 = 0.08 / (640 * 0.05)

#: The study's six rock sizes as per-axis scales of a base rock.
STUDY_ROCK_SCALES: tuple[tuple[float, float, float], ...] = (
    (1.0, 1.0, 1.0),
    (0.6, 0.6, 0.6),
    (0.5, 0.5, 0.5),
    (0.3, 0.3, 0.4),
    (0.25, 0.25, 0.4),
    (0.2, 0.2, 0.4),
)
#: Base rock (length, width, height) in metres: the largest of the six (lower than the camera, so
#: its top is seen).
BASE_ROCK_M = (0.5, 0.5, 0.3)


@dataclass(frozen=True)
class Rock:
    """A rock resting on the ground: footprint centre ``x_m, y_m`` (robot frame), full extents
    ``size_m`` (length, width, height in the rock's own frame before yaw), yaw about the ground normal.
    ``seed`` shapes irregular hulls."""

    kind: RockKind
    x_m: float
    y_m: float
    size_m: tuple[float, float, float]
    yaw_deg: float = 0.0
    seed: int = 0
    n_vertices: int = 10


@dataclass(frozen=True)
class Camera:
    """Pinhole camera looking forward, pitched down; ``position_m`` in the robot frame (on a Go2's
    head, 0.40 m above flat ground)."""

    position_m: tuple[float, float, float] = (0.30, 0.0, 0.05)
    pitch_down_deg: float = 20.0
    hfov_deg: float = 87.0
    vfov_deg: float = 58.0
    width_px: int = 212
    height_px: int = 120
    max_depth_m: float = 6.0


@dataclass(frozen=True, eq=False)
class Scene:
    """A rendered scene.

    ``xyz`` float32 (N, 3): noisy points; ``xyz_clean`` float64 (N, 3): the same hits without noise;
    ``rock_index`` int (N,): index into ``rocks`` or -1 for ground; ``visible_box_min/max`` (R, 3):
    axis-aligned box of each rock's noise-free visible points (NaN when a rock is not seen).
    """

    xyz: npt.NDArray[np.float32]
    xyz_clean: npt.NDArray[np.float64]
    rock_index: npt.NDArray[np.int64]
    rocks: tuple[Rock, ...]
    slope_deg: float
    slope_azimuth_deg: float
    camera: Camera
    visible_box_min: npt.NDArray[np.float64] = field(repr=False)
    visible_box_max: npt.NDArray[np.float64] = field(repr=False)
    sensor_origin: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def visible_volume_m3(self, i: int) -> float:
        return float(np.prod(self.visible_box_max[i] - self.visible_box_min[i]))

    def rock_points(self, i: int) -> npt.NDArray[np.float64]:
        return self.xyz_clean[self.rock_index == i]


class _Ground:
    """z = z0 + tan(slope) * (u . (x, y)) + bumps, u the uphill direction."""

    def __init__(self, slope_deg: float, azimuth_deg: float, height_m: float,
                 bump_m: float, bump_wavelength_m: float, seed: int) -> None:
        self.tan = math.tan(math.radians(slope_deg))
        az = math.radians(azimuth_deg)
        self.u = np.array([math.cos(az), math.sin(az)])
        self.z0 = -height_m
        self.bump = bump_m
        self.k = 2 * math.pi / bump_wavelength_m
        rng = np.random.default_rng(seed + 7919)
        self.phase = rng.uniform(0, 2 * math.pi, size=2)

    def height(self, x: npt.NDArray[np.float64], y: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        z = self.z0 + self.tan * (self.u[0] * x + self.u[1] * y)
        if self.bump:
            z = z + self.bump * np.sin(self.k * x + self.phase[0]) * np.cos(0.8 * self.k * y + self.phase[1])
        return z

    def normal(self, x: float, y: float) -> npt.NDArray[np.float64]:
        h = 1e-4
        gx = (self.height(np.array([x + h]), np.array([y])) - self.height(np.array([x - h]), np.array([y])))
        gy = (self.height(np.array([x]), np.array([y + h])) - self.height(np.array([x]), np.array([y - h])))
        n = np.array([-gx[0] / (2 * h), -gy[0] / (2 * h), 1.0])
        return n / np.linalg.norm(n)

    def intersect(self, o: npt.NDArray[np.float64], d: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Ray parameter of the first ground hit per ray (inf when none)."""
        dz_plane = d[:, 2] - self.tan * (d[:, :2] @ self.u)
        oz_plane = o[2] - self.z0 - self.tan * (o[:2] @ self.u)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(dz_plane < -1e-9, -oz_plane / dz_plane, np.inf)
        if self.bump:
            hit = np.isfinite(t)
            tt = t[hit]
            dd = d[hit]
            for _ in range(8):  # Newton on f(t) = z(t) - h(x(t), y(t)); the bumps are gentle
                p = o + tt[:, None] * dd
                f = p[:, 2] - self.height(p[:, 0], p[:, 1])
                eps = 1e-4
                p2 = o + (tt + eps)[:, None] * dd
                f2 = p2[:, 2] - self.height(p2[:, 0], p2[:, 1])
                tt = tt - f / ((f2 - f) / eps)
            t[hit] = np.where(tt > 0, tt, np.inf)
        return t


def _rock_frame(rock: Rock, ground: _Ground) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Rotation (local -> robot) and origin of a rock resting on the ground (bottom centre, 1 cm sunk)."""
    n = ground.normal(rock.x_m, rock.y_m)
    yaw = math.radians(rock.yaw_deg)
    fwd = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    ex = fwd - n * (fwd @ n)
    ex /= np.linalg.norm(ex)
    ey = np.cross(n, ex)
    rot = np.column_stack([ex, ey, n])
    z = ground.height(np.array([rock.x_m]), np.array([rock.y_m]))[0]
    origin = np.array([rock.x_m, rock.y_m, z]) - 0.01 * n
    return rot, origin


def hull_vertices(rock: Rock) -> npt.NDArray[np.float64]:
    """Vertices (local frame, bottom at z = 0) of an irregular convex rock with extents ``size_m``."""
    rng = np.random.default_rng(rock.seed)
    v = rng.normal(size=(rock.n_vertices, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    v *= rng.uniform(0.7, 1.0, size=(rock.n_vertices, 1))
    lo, hi = v.min(axis=0), v.max(axis=0)
    v = (v - lo) / (hi - lo)  # unit box, exactly touching every face
    size = np.asarray(rock.size_m)
    return (v - [0.5, 0.5, 0.0]) * size


def _halfspaces(rock: Rock) -> npt.NDArray[np.float64]:
    """Rows (nx, ny, nz, offset) with n . p + offset <= 0 inside (local frame)."""
    if rock.kind == "box":
        a, b, c = rock.size_m
        return np.array([[1, 0, 0, -a / 2], [-1, 0, 0, -a / 2], [0, 1, 0, -b / 2],
                         [0, -1, 0, -b / 2], [0, 0, 1, -c], [0, 0, -1, 0.0]])
    return np.asarray(ConvexHull(hull_vertices(rock)).equations)


def _intersect_rock(rock: Rock, rot: npt.NDArray[np.float64], origin: npt.NDArray[np.float64],
                    o: npt.NDArray[np.float64], d: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    ol = (o - origin) @ rot
    dl = d @ rot
    if rock.kind == "ellipsoid":
        half = np.asarray(rock.size_m) / 2
        centre = np.array([0.0, 0.0, half[2]])
        oo = (ol - centre) / half
        dd = dl / half
        a = np.einsum("ij,ij->i", dd, dd)
        b = 2 * dd @ oo
        c = oo @ oo - 1
        disc = b * b - 4 * a * c
        with np.errstate(invalid="ignore"):
            t = (-b - np.sqrt(disc)) / (2 * a)
        return np.where((disc >= 0) & (t > 0), t, np.inf)
    hs = _halfspaces(rock)
    normals, offsets = hs[:, :3], hs[:, 3]
    denom = dl @ normals.T  # (R, P)
    num = -(offsets + ol @ normals.T)  # n.(o + t d) + off <= 0  <=>  t denom <= num
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = num / denom
    t_enter = np.where(denom < 0, ratio, -np.inf).max(axis=1)
    t_exit = np.where(denom > 0, ratio, np.inf).min(axis=1)
    parallel_out = ((denom == 0) & (num < 0)).any(axis=1)
    hit = (t_enter <= t_exit) & (t_enter > 0) & ~parallel_out
    return np.where(hit, t_enter, np.inf)


def camera_rays(camera: Camera, body_pitch_up_deg: float = 0.0) -> tuple[
        npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Ray origin (3,), unit directions (H*W, 3) and the optical axis (3,), in the robot frame.

    ``body_pitch_up_deg``: the robot's body pitch (nose up positive), e.g. standing on a slope; the
    camera is fixed to the body and its pose turns with it about the robot origin."""
    w, h = camera.width_px, camera.height_px
    fx = (w / 2) / math.tan(math.radians(camera.hfov_deg) / 2)
    fy = (h / 2) / math.tan(math.radians(camera.vfov_deg) / 2)
    u, v = np.meshgrid(np.arange(w) + 0.5 - w / 2, np.arange(h) + 0.5 - h / 2)
    # optical frame (x right, y down, z forward) -> robot frame (x forward, y left, z up)
    d_opt = np.stack([u.ravel() / fx, v.ravel() / fy, np.ones(w * h)], axis=1)
    to_robot = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    rot = _pitch_down(camera.pitch_down_deg) @ to_robot
    body = _pitch_down(-body_pitch_up_deg)
    rot = body @ rot
    d = d_opt @ rot.T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    axis = rot @ np.array([0.0, 0.0, 1.0])
    return body @ np.asarray(camera.position_m, dtype=float), d, axis


def _pitch_down(deg: float) -> npt.NDArray[np.float64]:
    """Rotation about the robot's y axis that turns +x down by ``deg``."""
    p = math.radians(deg)
    return np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])


def make_scene(rocks: tuple[Rock, ...] | list[Rock] = (), *, slope_deg: float = 0.0,
               slope_azimuth_deg: float = 0.0, ground_height_m: float = 0.35,
               bump_m: float = 0.0, bump_wavelength_m: float = 2.5, camera: Camera | None = None,
               noise: bool = True, body_on_slope: bool = True, seed: int = 0) -> Scene:
    """Render ``rocks`` on a sloped ground seen by ``camera``; deterministic for a given ``seed``.

    With ``body_on_slope`` the robot stands on the slope: its body (and the camera) pitches with the
    ground along the forward axis, as a legged robot's does."""
    camera = camera or Camera()
    rocks = tuple(rocks)
    ground = _Ground(slope_deg, slope_azimuth_deg, ground_height_m, bump_m, bump_wavelength_m, seed)
    body_pitch = slope_deg * math.cos(math.radians(slope_azimuth_deg)) if body_on_slope else 0.0
    o, d, axis = camera_rays(camera, body_pitch)
    t_all = [ground.intersect(o, d)]
    for rock in rocks:
        rot, origin = _rock_frame(rock, ground)
        t_all.append(_intersect_rock(rock, rot, origin, o, d))
    t_stack = np.stack(t_all, axis=1)
    which = np.argmin(t_stack, axis=1)
    t = t_stack[np.arange(len(d)), which]
    depth = t * (d @ axis)
    keep = np.isfinite(t) & (depth <= camera.max_depth_m)
    t, d, depth, which = t[keep], d[keep], depth[keep], which[keep]
    clean = o + t[:, None] * d
    if noise:
        rng = np.random.default_rng(seed)
        eps = rng.normal(size=len(t)) * DEPTH_NOISE_PER_M2 * depth**2
        noisy = o + (t * (1 + eps / depth))[:, None] * d
    else:
        noisy = clean.copy()
    rock_index = which.astype(np.int64) - 1
    vmin = np.full((len(rocks), 3), np.nan)
    vmax = np.full((len(rocks), 3), np.nan)
    for i in range(len(rocks)):
        pts = clean[rock_index == i]
        if len(pts):
            vmin[i], vmax[i] = pts.min(axis=0), pts.max(axis=0)
    return Scene(xyz=noisy.astype(np.float32), xyz_clean=clean, rock_index=rock_index, rocks=rocks,
                 slope_deg=slope_deg, slope_azimuth_deg=slope_azimuth_deg, camera=camera,
                 visible_box_min=vmin, visible_box_max=vmax,
                 sensor_origin=(float(o[0]), float(o[1]), float(o[2])))


def study_rocks(kind: RockKind = "hull", *, x_m: float = 2.0, y_m: float = 0.0, yaw_deg: float = 30.0,
                seed: int = 0) -> list[Rock]:
    """The study's six rocks (largest first), each to be shown alone at ``x_m, y_m``."""
    return [Rock(kind, x_m, y_m, (BASE_ROCK_M[0] * sx, BASE_ROCK_M[1] * sy, BASE_ROCK_M[2] * sz),
                 yaw_deg=yaw_deg, seed=seed)
            for sx, sy, sz in STUDY_ROCK_SCALES]


def camera_for_points(n_points: int, **kwargs: float) -> Camera:
    """A camera whose resolution gives roughly ``n_points`` hits on a flat scene (4:3 pixels aspect
    as the default 87 x 58 degree field of view)."""
    base = Camera(**kwargs)  # type: ignore[arg-type]
    hit_fraction = 0.78
    aspect = base.width_px / base.height_px
    h = round(math.sqrt(n_points / hit_fraction / aspect))
    w = round(h * aspect)
    return Camera(position_m=base.position_m, pitch_down_deg=base.pitch_down_deg, hfov_deg=base.hfov_deg,
                  vfov_deg=base.vfov_deg, width_px=w, height_px=h, max_depth_m=base.max_depth_m)


#: Camera of most tests: about 43k points per frame (moderate, to keep the suite fast).
TEST_CAMERA = Camera(width_px=320, height_px=180)
#: Camera of the issue's 100k-point frames.
FULL_CAMERA = camera_for_points(100_000)
