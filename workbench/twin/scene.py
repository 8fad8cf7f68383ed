"""Scene building: fill the MJCF template ``sim_replay/twin.xml`` with a ground, a rock and the arm.

Two grounds: a :class:`HeightFieldGround` (the campaign's terrain: a colliding height field plus a
non-colliding triangle-mesh copy for ray casting, ten times faster to ray-cast, TWIN.md) and a
:class:`PlaneGround` (an inclined plane, for physics checks and for twins fitted to a local plane).

Heights never pass through MJCF ``elevation`` (listed top row first); ``hfield_data`` is written
after compiling, bottom row first like :class:`~workbench.twin.heightmap.HeightMap`, with the geom at
z = Hmin and size[2] = Hmax - Hmin so world z equals the height map.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from string import Template
from typing import Any

import numpy as np
import numpy.typing as npt

from workbench.core import SimError, require
from workbench.twin.config import ArmConfig, PhysicsConfig
from workbench.twin.heightmap import HeightMap
from workbench.twin.quaternion import mujoco_quat
from workbench.twin.rock import RockShape

__all__ = ["RAY_GROUPS", "Ground", "HeightFieldGround", "PlaneGround", "build_model", "template_path"]

FloatArray = npt.NDArray[np.float64]

RAY_GROUPS = np.array([0, 1, 0, 1, 0, 0], dtype=np.uint8)
"""Geom groups the camera sees: 1 (rock) and 3 (ray-cast ground); not 2 (height field) or 4 (tool)."""

ROCK_RGBA = "0.45 0.41 0.38 1"
GROUND_RGBA = "0.70 0.62 0.50 1"


@dataclass(frozen=True)
class HeightFieldGround:
    """The campaign terrain."""

    hmap: HeightMap


@dataclass(frozen=True)
class PlaneGround:
    """An infinite plane through ``point_m`` with upward unit ``normal`` (both world frame)."""

    point_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)

    @staticmethod
    def inclined(slope_rad: float, downhill_heading_rad: float = 0.0) -> PlaneGround:
        """A plane through the origin sloping down by ``slope_rad`` towards ``downhill_heading_rad``."""
        s = np.sin(slope_rad)
        n = (s * np.cos(downhill_heading_rad), s * np.sin(downhill_heading_rad), float(np.cos(slope_rad)))
        return PlaneGround(normal=(float(n[0]), float(n[1]), float(n[2])))

    def height_at(self, x_m: npt.ArrayLike, y_m: npt.ArrayLike) -> FloatArray:
        px, py, pz = self.point_m
        nx, ny, nz = self.normal
        x = np.asarray(x_m, dtype=np.float64)
        y = np.asarray(y_m, dtype=np.float64)
        return np.asarray(pz - (nx * (x - px) + ny * (y - py)) / nz, dtype=np.float64)


Ground = HeightFieldGround | PlaneGround


def template_path() -> Path:
    """Where the MJCF template lives: ``<repo>/sim_replay/twin.xml``."""
    return Path(__file__).resolve().parents[2] / "sim_replay" / "twin.xml"


def _fmt(values: npt.ArrayLike) -> str:
    return " ".join(f"{v:.9g}" for v in np.asarray(values, dtype=np.float64).ravel())


def _quat_z_to(normal: FloatArray) -> FloatArray:
    """Quaternion (x, y, z, w) turning +z onto the unit ``normal`` by the shortest arc."""
    n = normal / np.linalg.norm(normal)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, n)
    s = float(np.linalg.norm(axis))
    c = float(np.dot(z, n))
    if s < 1e-12:
        return np.array([0.0, 0.0, 0.0, 1.0]) if c > 0 else np.array([1.0, 0.0, 0.0, 0.0])
    angle = np.arctan2(s, c)
    return np.concatenate([np.sin(angle / 2) * axis / s, [np.cos(angle / 2)]])


def _terrain_msh(hmap: HeightMap) -> bytes:
    """The height map as a MuJoCo binary ``.msh`` triangle mesh (two triangles per cell)."""
    n = hmap.n
    axis = hmap.axis_m()
    xx, yy = np.meshgrid(axis, axis)
    verts = np.column_stack([xx.ravel(), yy.ravel(), hmap.heights_m.ravel()]).astype(np.float32)
    idx = np.arange(n * n, dtype=np.int32).reshape(n, n)
    a = idx[:-1, :-1].ravel()
    b = idx[:-1, 1:].ravel()
    c = idx[1:, 1:].ravel()
    d = idx[1:, :-1].ravel()
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])]).astype(np.int32)
    return struct.pack("<4i", len(verts), 0, 0, len(faces)) + verts.tobytes() + faces.tobytes()


def _ground_xml(ground: Ground) -> tuple[str, str, dict[str, bytes]]:
    if isinstance(ground, HeightFieldGround):
        h = ground.hmap
        hmin = float(h.heights_m.min())
        span = max(float(h.heights_m.max()) - hmin, 1e-6)
        half = h.size_m / 2.0
        assets = (f'    <hfield name="terrain" nrow="{h.n}" ncol="{h.n}" size="{half:.9g} {half:.9g} '
                  f'{span:.9g} 0.5"/>\n    <mesh name="terrain_copy" file="terrain.msh" inertia="shell"/>')
        geoms = (f'    <geom name="ground" type="hfield" hfield="terrain" pos="0 0 {hmin:.9g}" group="2" '
                 f'rgba="{GROUND_RGBA}"/>\n'
                 f'    <geom name="ground_rays" type="mesh" mesh="terrain_copy" group="3" mass="0" '
                 f'rgba="{GROUND_RGBA}"/>')
        return assets, geoms, {"terrain.msh": _terrain_msh(h)}
    quat = _quat_z_to(np.asarray(ground.normal, dtype=np.float64))
    geoms = (f'    <geom name="ground" type="plane" size="50 50 0.1" pos="{_fmt(ground.point_m)}" '
             f'quat="{_fmt(mujoco_quat(quat))}" group="3" rgba="{GROUND_RGBA}"/>')
    return "", geoms, {}


def _rock_xml(rock: RockShape) -> tuple[str, str]:
    if rock.box_half_m is not None:
        geom = (f'      <geom name="rock" type="box" size="{_fmt(rock.box_half_m)}" '
                f'mass="{rock.mass_kg:.9g}" group="1" rgba="{ROCK_RGBA}"/>')
        return "", geom
    asset = (f'    <mesh name="rock_mesh" vertex="{_fmt(rock.vertices_m)}" '
             f'face="{" ".join(str(int(i)) for i in rock.faces.ravel())}"/>')
    geom = (f'      <geom name="rock" type="mesh" mesh="rock_mesh" mass="{rock.mass_kg:.9g}" group="1" '
            f'rgba="{ROCK_RGBA}"/>')
    return asset, geom


def build_model(ground: Ground, rock: RockShape, physics: PhysicsConfig, arm: ArmConfig) -> Any:
    """Compile the twin's ``mujoco.MjModel`` (height-field data filled in)."""
    mujoco = require("mujoco", "the MuJoCo twin")
    path = template_path()
    try:
        template = Template(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise SimError(f"{path}: cannot read the MJCF template ({err.strerror}); the sim_replay/ folder "
                       "must sit beside the workbench package") from err
    ground_assets, ground_geoms, files = _ground_xml(ground)
    rock_asset, rock_geom = _rock_xml(rock)
    tool_mu = physics.tool_mu
    xml = template.substitute(
        timestep=f"{physics.timestep_s:.9g}", impratio=f"{physics.impratio:.9g}",
        assets="\n".join(a for a in (ground_assets, rock_asset) if a), ground=ground_geoms,
        rock_geom=rock_geom, tool_radius=f"{arm.tool_radius_m:.9g}", tool_mass=f"{arm.tool_mass_kg:.9g}",
        mu=f"{physics.mu_static:.9g}", tool_condim="1" if tool_mu == 0 else "3",
        tool_mu=f"{tool_mu:.9g}", kp=f"{arm.kp_n_m:.9g}", kv=f"{arm.kv_n_s_m:.9g}",
        force_limit=f"{arm.force_limit_n:.9g}", hold_kp=f"{arm.hold_kp_n_m:.9g}",
        hold_kv=f"{arm.hold_kv_n_s_m:.9g}",
    )
    try:
        model = mujoco.MjModel.from_xml_string(xml, files)
    except ValueError as err:
        raise SimError(f"{path}: the filled-in twin does not compile ({err})") from err
    if isinstance(ground, HeightFieldGround):
        h = ground.hmap.heights_m
        hmin = float(h.min())
        span = max(float(h.max()) - hmin, 1e-6)
        adr = int(model.hfield_adr[0])
        model.hfield_data[adr: adr + h.size] = ((h - hmin) / span).ravel()
    return model
