"""One simulated experiment, in memory: place and settle a rock, walk up to it recording clouds,
push it with the arm recording the F/T sensor, and keep the ground truth.

Everything is deterministic in (config, seed, index): the campaign's terrain and rock shapes come
from ``seed``, the run's placement and sensor noise from ``(seed, index)``; clocks start at
``campaign.start_time_ns + index * run_spacing_s`` (never the wall clock).

Timeline of a run (offsets from its start):

1. approach, ``approach.distance_m / approach.speed_m_s``: the base walks along the push heading;
   a cloud every 1 / ``camera.rate_hz`` (first at 0, last at the stop);
2. ``arm.move_to_start_s``: the tool moves from its stowed pose to the push start (kinematic);
3. the push (physics): ``arm.hold_before_s`` still (tare window), the move, ``arm.hold_after_s``.

The F/T sensor streams over the whole run at ``ft.rate_hz`` (before the push it reads the tool's
weight); ``/tf`` streams at ``approach.tf_rate_hz``; the end-effector pose at ``arm.ee_rate_hz``
during the push.

Frames: ``odom`` (the simulation's world, z up) -> ``base_link`` (gravity aligned, x forward along
the push heading, z up, origin on the ground under the base) -> ``camera_optical_frame`` (static;
x right, y down, z forward) and -> ``ft_sensor`` (the tool: x the push axis along the ground, z the
ground normal at the rock; origin at the tool's centre).
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from workbench.core import SimError, config_from_mapping, config_hash, config_to_dict
from workbench.decode import Pose, Transform, matrix_to_quaternion
from workbench.sim.camera import CloudFrame, optical_rotation, pixel_rays, render_cloud
from workbench.sim.config import TERRAIN_CLASSES, SimConfig, TerrainClass, TerrainConfig
from workbench.sim.rock import make_rock
from workbench.sim.terrain import fit_ground_plane, generate_height_map
from workbench.twin import (
    HeightFieldGround,
    HeightMap,
    PushFrame,
    PushTrace,
    PushTwin,
    RockClass,
    RockShape,
    SettleResult,
    coulomb_push_force_n,
    mujoco_quat,
    plan_push_frame,
    push_targets,
)

__all__ = [
    "FRAME_BASE",
    "FRAME_CAMERA",
    "FRAME_FT",
    "FRAME_ODOM",
    "TRUTH_SCHEMA",
    "ExperimentResult",
    "WrenchSeries",
    "campaign_height_map",
    "campaign_rock",
    "classify_slope",
    "plan_run",
    "run_name",
    "simulate_experiment",
    "truth_height_map",
]

FloatArray = npt.NDArray[np.float64]

FRAME_ODOM = "odom"
FRAME_BASE = "base_link"
FRAME_CAMERA = "camera_optical_frame"
FRAME_FT = "ft_sensor"
TRUTH_SCHEMA = "workbench.sim.truth/1"
GRAVITY_M_S2 = 9.81

_STREAM_TERRAIN = 0x7E44
_STREAM_ROCK = 0x40C4
_STREAM_PLACE = 0x51AC
_STREAM_CLOUD = 0xC10D
_STREAM_FT = 0xF7F7


@dataclass(frozen=True)
class WrenchSeries:
    """F/T samples (n): ``log_time_ns`` on the simulation clock, ``stamp_ns`` the sensor's header
    stamps (log time + clock offset), ``force_n`` / ``torque_nm`` (n, 3) as measured (bias and noise
    included) and ``force_clean_n`` / ``torque_clean_nm`` without them, in ``frame_id``."""

    log_time_ns: npt.NDArray[np.int64]
    stamp_ns: npt.NDArray[np.int64]
    force_n: FloatArray
    torque_nm: FloatArray
    force_clean_n: FloatArray
    torque_clean_nm: FloatArray
    frame_id: str = FRAME_FT


@dataclass(frozen=True)
class ExperimentResult:
    """Everything one run produced, ready to be written as a bag by :func:`write_experiment`."""

    name: str
    index: int
    seed: int
    rock: str
    terrain: TerrainClass
    start_ns: int
    end_ns: int
    clouds: tuple[CloudFrame, ...]
    wrench: WrenchSeries
    tf: tuple[Transform, ...]
    tf_static: tuple[Transform, ...]
    ee_poses: tuple[Pose, ...]
    truth: Mapping[str, Any]
    cloud_frame_id: str = FRAME_CAMERA


def run_name(terrain: str, rock: str, index: int) -> str:
    """Bag name of a run: ``sim_<terrain>_<rock>_run<NNN>`` (index zero-padded to 3 digits), like the
    study's ``..._<slope>_<rock>_...`` names."""
    return f"sim_{terrain}_{rock}_run{index:03d}"


def classify_slope(slope_rad: float, threshold_rad: float) -> TerrainClass:
    """``uphill`` above +threshold, ``downhill`` below -threshold, else ``flat`` (slope signed along
    the push, positive uphill)."""
    if slope_rad > threshold_rad:
        return "uphill"
    if slope_rad < -threshold_rad:
        return "downhill"
    return "flat"


def plan_run(config: SimConfig, index: int) -> tuple[RockClass, TerrainClass]:
    """Rock and requested terrain class of run ``index``.

    Rocks cycle through the table; classes follow a deterministic largest-deficit schedule over
    ``index // n_rocks`` with ``campaign.proportions``, so every rock sees the classes in those
    proportions (equal thirds: 90 runs = 6 rocks x 3 classes x 5)."""
    if index < 0:
        raise SimError(f"run index must be >= 0; got {index}")
    table = config.rocks.table
    rock = table[index % len(table)]
    weights = np.asarray(config.campaign.proportions, dtype=np.float64)
    weights = weights / weights.sum()
    counts = np.zeros(3)
    choice = 0
    for k in range(index // len(table) + 1):
        deficit = weights * (k + 1) - counts
        choice = int(np.argmax(deficit))
        counts[choice] += 1
    return rock, TERRAIN_CLASSES[choice]


@functools.lru_cache(maxsize=4)
def campaign_height_map(terrain: TerrainConfig, seed: int) -> HeightMap:
    """The campaign's terrain (cached per process)."""
    return generate_height_map(terrain, seed)


def campaign_rock(config: SimConfig, seed: int, rock: RockClass) -> RockShape:
    """The campaign's shape of ``rock`` (the same for every run of that rock, like the study's models)."""
    k = [r.name for r in config.rocks.table].index(rock.name)
    return make_rock(rock, config.rocks, np.random.default_rng([seed, _STREAM_ROCK, k]))


def truth_height_map(truth: Mapping[str, Any]) -> HeightMap:
    """The campaign terrain of a run, generated again from what its truth sidecar records of it
    (``terrain_map``: the generator's settings and seed; the sidecar does not hold the heights).

    Raises :class:`SimError` when the sidecar has no terrain record (it is not from the simulator)
    and :class:`~workbench.core.ConfigError` when the recorded settings are out of range."""
    try:
        terrain_map = truth["terrain_map"]
        settings = terrain_map["config"]
        seed = int(terrain_map["seed"])
        if not isinstance(settings, Mapping):
            raise TypeError(f"terrain_map.config is {type(settings).__name__}, not a table")
    except (KeyError, TypeError, ValueError) as err:
        raise SimError(f"truth sidecar of run {truth.get('name', '?')!r} has no terrain record ({err!r}); "
                       "it must come from workbench.sim") from err
    terrain = config_from_mapping(TerrainConfig, settings, where="truth sidecar", prefix="terrain.")
    return campaign_height_map(terrain, seed)


def _rotation_zyx(yaw: float, pitch: float, roll: float) -> FloatArray:
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return np.asarray(rz @ ry @ rx, dtype=np.float64)


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation about z."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def _xyzw(rot: FloatArray) -> tuple[float, float, float, float]:
    x, y, z, w = matrix_to_quaternion(rot)
    return (float(x), float(y), float(z), float(w))


def _slope_along(grad: tuple[float, float], heading: float) -> float:
    return math.atan(grad[0] * math.cos(heading) + grad[1] * math.sin(heading))


@dataclass(frozen=True)
class _Placement:
    xy: FloatArray
    heading_rad: float
    slope_rad: float


def _draw_placement(config: SimConfig, hmap: HeightMap, rock: RockShape, wanted: TerrainClass,
                    rng: np.random.Generator) -> _Placement:
    camp = config.campaign
    thr = camp.terrain_threshold_rad
    margin = camp.class_margin_rad
    fit_radius = max(0.25, 1.2 * rock.radius_m)
    behind = config.arm.reach_m + config.arm.approach_gap_m + rock.radius_m + config.approach.distance_m
    limit = hmap.size_m / 2.0 - 0.3
    extent = min(camp.placement_extent_m, limit - rock.radius_m)
    for _ in range(2000):
        xy = rng.uniform(-extent, extent, size=2)
        _, grad = fit_ground_plane(hmap, float(xy[0]), float(xy[1]), fit_radius)
        flat_spot = math.hypot(*grad) < 1e-9
        ascent = float(rng.uniform(0, 2 * np.pi)) if flat_spot else math.atan2(grad[1], grad[0])
        jitter = float(rng.uniform(-camp.heading_jitter_rad, camp.heading_jitter_rad))
        if wanted == "uphill":
            heading = ascent + jitter
        elif wanted == "downhill":
            heading = ascent + math.pi + jitter
        else:
            heading = ascent + (math.pi / 2.0 if rng.uniform() < 0.5 else -math.pi / 2.0) + jitter
        heading = math.remainder(heading, 2.0 * math.pi)
        slope = _slope_along(grad, heading)
        ok = {"uphill": slope > thr + margin, "downhill": slope < -(thr + margin),
              "flat": abs(slope) < max(thr - margin, thr / 2.0)}[wanted]
        start = xy - behind * np.array([math.cos(heading), math.sin(heading)])
        if ok and np.all(np.abs(start) <= limit):
            return _Placement(xy=xy, heading_rad=heading, slope_rad=slope)
    raise SimError(f"no place on the terrain gives a {wanted} push for rock {rock.name!r}; widen "
                   "'campaign.placement_extent_m' or lower 'campaign.terrain_threshold_rad'")


def _spawn_pose(config: SimConfig, hmap: HeightMap, rock: RockShape, xy: FloatArray,
                rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
    tilt = config.rocks.spawn_tilt_rad
    rot = _rotation_zyx(float(rng.uniform(0, 2 * np.pi)), float(rng.uniform(-tilt, tilt)),
                        float(rng.uniform(-tilt, tilt)))
    verts = rock.vertices_m @ rot.T
    r = rock.radius_m
    gx, gy = np.meshgrid(np.linspace(-r, r, 9), np.linspace(-r, r, 9))
    ground = hmap.height_at(xy[0] + gx, xy[1] + gy)
    z = float(ground.max()) - float(verts[:, 2].min()) + config.rocks.spawn_clearance_m
    return np.array([xy[0], xy[1], z]), matrix_to_quaternion(rot)


def _interp_rows(t: FloatArray, tp: FloatArray, fp: FloatArray) -> FloatArray:
    return np.column_stack([np.interp(t, tp, fp[:, k]) for k in range(fp.shape[1])])


def simulate_experiment(config: SimConfig, seed: int, index: int) -> ExperimentResult:
    """Simulate run ``index`` of the campaign with ``seed``, entirely in memory.

    Raises :class:`SimError` when no placement of the rock settles within
    ``physics.max_attempts`` tries."""
    rock_class, wanted = plan_run(config, index)
    hmap = campaign_height_map(config.terrain, seed)
    rock = campaign_rock(config, seed, rock_class)
    ground = HeightFieldGround(hmap)
    camp = config.campaign
    fit_radius = max(0.25, 1.2 * rock.radius_m)
    with PushTwin(ground, rock, config.physics, config.arm) as twin:
        placement = None
        settle = None
        attempts = 0
        slope = 0.0
        for attempt in range(config.physics.max_attempts):
            attempts = attempt + 1
            rng = np.random.default_rng([seed, _STREAM_PLACE, index, attempt])
            cand = _draw_placement(config, hmap, rock, wanted, rng)
            pos, quat = _spawn_pose(config, hmap, rock, cand.xy, rng)
            twin.place_rock(pos, quat)
            result = twin.settle()
            if not result.settled:
                continue
            _, grad = fit_ground_plane(hmap, float(result.position_m[0]), float(result.position_m[1]),
                                       fit_radius)
            slope = _slope_along(grad, cand.heading_rad)
            if classify_slope(slope, camp.terrain_threshold_rad) != wanted:
                continue
            placement, settle = cand, result
            break
        if placement is None or settle is None:
            raise SimError(f"run {index} (seed {seed}): rock {rock.name!r} did not settle as a {wanted} push "
                           f"in {config.physics.max_attempts} placements; raise 'physics.max_attempts' or "
                           "'physics.settle_timeout_s'")
        h0, grad = fit_ground_plane(hmap, float(settle.position_m[0]), float(settle.position_m[1]),
                                    fit_radius)
        normal = np.array([-grad[0], -grad[1], 1.0])
        normal /= np.linalg.norm(normal)
        heading = placement.heading_rad
        frame, push_height = plan_push_frame(twin, heading, normal, config.arm)
        start_ns = camp.start_time_ns + round(index * camp.run_spacing_s * 1e9)
        timeline = _Timeline.build(config, start_ns)
        forward = np.array([math.cos(heading), math.sin(heading)])
        base_final = frame.origin_m[:2] - config.arm.reach_m * forward
        path = _BasePath(config, hmap, base_final, heading)

        cloud_rng = np.random.default_rng([seed, _STREAM_CLOUD, index])
        clouds = _record_clouds(config, twin, path, timeline, cloud_rng)
        rock_vertices_settled = twin.rock_vertices_world()
        twin.place_arm(frame)
        targets = push_targets(config.arm, config.physics.timestep_s)
        record_every = timeline.record_every
        trace = twin.push(targets, record_every=record_every)

    truth_extra = {"h0": h0, "grad": grad}
    return _assemble(config, seed, index, rock, rock_class, wanted, placement, settle, attempts, slope,
                     frame, push_height, timeline, path, clouds, trace, rock_vertices_settled, truth_extra,
                     hmap)


@dataclass(frozen=True)
class _Timeline:
    start_ns: int
    approach_end_ns: int
    push_start_ns: int
    record_every: int
    ft_period_ns: int

    @staticmethod
    def build(config: SimConfig, start_ns: int) -> _Timeline:
        dt = config.physics.timestep_s
        per_sample = 1.0 / (config.ft.rate_hz * dt)
        record_every = round(per_sample)
        if record_every < 1 or abs(per_sample - record_every) > 1e-9:
            raise SimError(f"'ft.rate_hz' {config.ft.rate_hz} must divide the physics rate "
                           f"{1.0 / dt:.0f} Hz")
        period_ns = round(record_every * dt * 1e9)
        app_ns = round(config.approach.distance_m / config.approach.speed_m_s * 1e9)
        move_ns = round(config.arm.move_to_start_s * 1e9)
        push_start = start_ns + app_ns + move_ns
        push_start += (-(push_start - start_ns)) % period_ns  # F/T samples on one grid
        return _Timeline(start_ns=start_ns, approach_end_ns=start_ns + app_ns, push_start_ns=push_start,
                         record_every=record_every, ft_period_ns=period_ns)


class _BasePath:
    """The robot base during the approach: a straight walk at constant speed ending at ``final_xy``."""

    def __init__(self, config: SimConfig, hmap: HeightMap, final_xy: FloatArray, heading: float) -> None:
        self.config = config
        self.hmap = hmap
        self.final_xy = np.asarray(final_xy, dtype=np.float64)
        self.heading = heading
        self.forward = np.array([math.cos(heading), math.sin(heading)])
        self.rotation = _rotation_zyx(heading, 0.0, 0.0)

    def position(self, t_s: float) -> FloatArray:
        a = self.config.approach
        remaining = max(a.distance_m - a.speed_m_s * max(t_s, 0.0), 0.0)
        xy = self.final_xy - remaining * self.forward
        return np.array([xy[0], xy[1], float(self.hmap.height_at(xy[0], xy[1]))])


def _camera_in_base(config: SimConfig) -> tuple[FloatArray, FloatArray]:
    a = config.approach
    return np.array([a.camera_forward_m, 0.0, a.camera_height_m]), optical_rotation(a.camera_pitch_rad)


def _record_clouds(config: SimConfig, twin: PushTwin, path: _BasePath, timeline: _Timeline,
                   rng: np.random.Generator) -> tuple[CloudFrame, ...]:
    cam_pos, cam_rot = _camera_in_base(config)
    rays = pixel_rays(config.camera)
    app_s = (timeline.approach_end_ns - timeline.start_ns) / 1e9
    period_ns = round(1e9 / config.camera.rate_hz)
    n_frames = math.floor(app_s * config.camera.rate_hz + 1e-9) + 1
    frames = []
    for k in range(n_frames):
        t_ns = timeline.start_ns + k * period_ns
        t_s = (t_ns - timeline.start_ns) / 1e9
        base = path.position(t_s)
        origin = base + path.rotation @ cam_pos
        frames.append(render_cloud(twin, origin, path.rotation @ cam_rot, config.camera, rng, t_ns,
                                   rays_optical=rays))
    return tuple(frames)


def _triple(v: FloatArray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _smoothstep(x: FloatArray) -> FloatArray:
    x = np.clip(x, 0.0, 1.0)
    return np.asarray(x * x * (3 - 2 * x), dtype=np.float64)


def _assemble(config: SimConfig, seed: int, index: int, rock: RockShape, rock_class: RockClass,
              wanted: TerrainClass, placement: _Placement, settle: SettleResult, attempts: int, slope: float,
              frame: PushFrame, push_height: float, timeline: _Timeline, path: _BasePath,
              clouds: tuple[CloudFrame, ...], trace: PushTrace, rock_vertices_settled: FloatArray,
              extra: Mapping[str, Any], hmap: HeightMap) -> ExperimentResult:
    ft = config.ft
    terrain = classify_slope(slope, config.campaign.terrain_threshold_rad)
    name = run_name(terrain, rock.name, index)
    t0 = timeline.start_ns
    push0 = timeline.push_start_ns
    phys_ns = push0 + np.rint(trace.time_s * 1e9).astype(np.int64)
    end_ns = int(phys_ns[-1])

    # F/T: the tool's weight before the push, the physics after.
    weight = frame.rotation.T @ np.array([0.0, 0.0, config.arm.tool_mass_kg * GRAVITY_M_S2])
    pre_ns = np.arange(t0, int(phys_ns[0]), timeline.ft_period_ns, dtype=np.int64)
    log_ns = np.concatenate([pre_ns, phys_ns])
    f_clean = np.vstack([np.tile(weight, (pre_ns.size, 1)), trace.force_n])
    tq_clean = np.vstack([np.zeros((pre_ns.size, 3)), trace.torque_nm])
    rng = np.random.default_rng([seed, _STREAM_FT, index])
    f_meas = f_clean + np.asarray(ft.bias_force_n) + rng.normal(scale=ft.noise_force_n, size=f_clean.shape)
    tq_meas = tq_clean + np.asarray(ft.bias_torque_nm) + rng.normal(scale=ft.noise_torque_nm,
                                                                    size=tq_clean.shape)
    wrench = WrenchSeries(log_time_ns=log_ns, stamp_ns=log_ns + ft.clock_offset_ns, force_n=f_meas,
                          torque_nm=tq_meas, force_clean_n=f_clean, torque_clean_nm=tq_clean)

    # Tool positions in the base frame over the whole run (stowed, moving, pushing).
    base_final = path.position(1e9)
    rot_base = path.rotation
    stow = np.asarray(config.arm.stow_position_m, dtype=np.float64)
    start_in_base = (frame.origin_m - base_final) @ rot_base
    tool_rot_base = rot_base.T @ frame.rotation
    tool_in_base_phys = (trace.tool_m - base_final) @ rot_base

    def tool_in_base(t_ns: npt.NDArray[np.int64]) -> FloatArray:
        move0 = timeline.approach_end_ns
        span = max(push0 - move0, 1)
        a = _smoothstep((t_ns - move0) / span)[:, None]
        kin = stow[None, :] * (1 - a) + start_in_base[None, :] * a
        phys = _interp_rows(t_ns.astype(np.float64), phys_ns.astype(np.float64), tool_in_base_phys)
        return np.where((t_ns >= phys_ns[0])[:, None], phys, kin)

    tf_period = round(1e9 / config.approach.tf_rate_hz)
    tf_ns = np.arange(t0, end_ns + 1, tf_period, dtype=np.int64)
    tool_tf = tool_in_base(tf_ns)
    tool_q = _xyzw(tool_rot_base)
    base_q = _yaw_quat(path.heading)
    tf: list[Transform] = []
    for i, t in enumerate(tf_ns):
        p = path.position((int(t) - t0) / 1e9)
        tf.append(Transform(int(t), FRAME_ODOM, FRAME_BASE, (float(p[0]), float(p[1]), float(p[2])), base_q,
                            static=False))
        tp = tool_tf[i]
        tf.append(Transform(int(t), FRAME_BASE, FRAME_FT, (float(tp[0]), float(tp[1]), float(tp[2])), tool_q,
                            static=False))
    cam_pos, cam_rot = _camera_in_base(config)
    tf_static = (Transform(t0, FRAME_BASE, FRAME_CAMERA, (float(cam_pos[0]), float(cam_pos[1]),
                                                          float(cam_pos[2])), _xyzw(cam_rot), static=True),)

    ee_step = max(1, round(config.ft.rate_hz / config.arm.ee_rate_hz))
    ee = tuple(Pose(int(phys_ns[i]), FRAME_BASE, _triple(tool_in_base_phys[i]), tool_q)
               for i in range(0, phys_ns.size, ee_step))

    truth = _truth(config, seed, index, rock, rock_class, wanted, terrain, placement, settle, attempts,
                   slope, frame, push_height, timeline, trace, phys_ns, rock_vertices_settled, extra, hmap,
                   name, end_ns, base_final)
    return ExperimentResult(name=name, index=index, seed=seed, rock=rock.name, terrain=terrain, start_ns=t0,
                            end_ns=end_ns, clouds=clouds, wrench=wrench, tf=tuple(tf), tf_static=tf_static,
                            ee_poses=ee, truth=truth)


def _r(x: float, nd: int = 9) -> float:
    return float(round(float(x), nd))


def _vec(v: npt.ArrayLike, nd: int = 9) -> list[float]:
    return [_r(x, nd) for x in np.asarray(v, dtype=np.float64).ravel()]


def _truth(config: SimConfig, seed: int, index: int, rock: RockShape, rock_class: RockClass,
           wanted: TerrainClass, terrain: TerrainClass, placement: _Placement, settle: SettleResult,
           attempts: int, slope: float, frame: PushFrame, push_height: float, timeline: _Timeline,
           trace: PushTrace, phys_ns: npt.NDArray[np.int64], rock_vertices_settled: FloatArray,
           extra: Mapping[str, Any], hmap: HeightMap, name: str, end_ns: int, base_final: FloatArray
           ) -> dict[str, Any]:
    phys = config.physics
    arm = config.arm
    disp = trace.rock_m[-1] - trace.rock_m[0]
    displacement = float(np.linalg.norm(disp))
    push_force = trace.force_n[:, 0]
    hold = (trace.time_s > 0.1) & (trace.time_s < arm.hold_before_s)
    tare = float(push_force[hold].mean()) if np.any(hold) else float(push_force[0])
    peak = float((push_force - tare).max())
    required = coulomb_push_force_n(rock.mass_kg, phys.mu_static, slope, GRAVITY_M_S2)
    contact = np.flatnonzero(push_force - tare > 0.5)
    record = {
        "schema": TRUTH_SCHEMA,
        "generator": "workbench.sim",
        "name": name,
        "run": index,
        "seed": seed,
        "config_hash": config_hash(config),
        "rock": rock.name,
        "rock_scale": list(rock_class.scale),
        "mass_kg": _r(rock.mass_kg),
        "volume_m3": _r(rock.volume_m3, 12),
        "density_kg_m3": _r(rock.density_kg_m3, 3),
        "rock_vertices_m": [_vec(v) for v in rock.vertices_m],
        "rock_faces": rock.faces.tolist(),
        "rock_position_m": _vec(settle.position_m),
        "rock_quat_wxyz": _vec(mujoco_quat(settle.quat_xyzw)),
        "rock_final_position_m": _vec(trace.rock_m[-1]),
        "rock_final_quat_wxyz": _vec(mujoco_quat(trace.rock_quat_xyzw[-1])),
        "rock_bottom_z_m": _r(float(rock_vertices_settled[:, 2].min())),
        "settle_time_s": _r(settle.time_s, 4),
        "attempts": attempts,
        "mu": _r(phys.mu_static),
        "mu_static": _r(phys.mu_static),
        "mu_kinetic": _r(phys.mu_kinetic),
        "tool_mu": _r(phys.tool_mu),
        "kp_n_m": _r(arm.kp_n_m),
        "force_limit_n": _r(arm.force_limit_n),
        "slope_rad": _r(slope),
        "terrain": terrain,
        "terrain_requested": wanted,
        "terrain_threshold_rad": _r(config.campaign.terrain_threshold_rad),
        "ground_height_m": _r(extra["h0"]),
        "ground_gradient": _vec(extra["grad"]),
        "push_heading_rad": _r(placement.heading_rad),
        "push_axis": _vec(frame.push_axis),
        "push_frame_rotation": [_vec(row) for row in frame.rotation],
        "push_start_m": _vec(frame.origin_m),
        "push_height_m": _r(push_height),
        "push_distance_m": _r(arm.push_distance_m),
        "push_speed_m_s": _r(arm.push_speed_m_s),
        "push_force_coulomb_n": _r(required, 6),
        "moved_coulomb": bool(required < arm.force_limit_n),
        "peak_push_force_n": _r(peak, 6),
        "moved": bool(displacement > arm.moved_threshold_m),
        "displacement_m": _r(displacement),
        "moved_threshold_m": _r(arm.moved_threshold_m),
        "base_stop_m": _vec(base_final),
        "times_ns": {
            "start": timeline.start_ns,
            "approach_end": timeline.approach_end_ns,
            "push_start": timeline.push_start_ns,
            "contact": int(phys_ns[contact[0]]) if contact.size else None,
            "end": end_ns,
        },
        "frames": {"world": FRAME_ODOM, "base": FRAME_BASE, "camera": FRAME_CAMERA, "ft": FRAME_FT},
        "terrain_map": {
            "seed": seed,
            "config": config_to_dict(config.terrain),
            "features": [_vec(f, 6) for f in hmap.features],
            "row_order": "bottom row first (row 0 at y = -size_m / 2), columns along x",
        },
        "config": config_to_dict(config),
    }
    # Plain JSON data (lists, not tuples): the in-memory truth equals what the sidecar holds.
    return json.loads(json.dumps(record, allow_nan=False))  # type: ignore[no-any-return]
