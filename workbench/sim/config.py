"""Simulation parameters: one frozen dataclass per concern, all nested in :class:`SimConfig`.

Every value has a default (the study's where the study gives one, TWIN.md's measured settings for
the solver) and a declared range checked on construction. Load from TOML with
``workbench.core.load_config(SimConfig, path, section="sim")``; nested tables map to the nested
classes (``[sim.physics]``, ``[[sim.rocks.table]]`` ...). The twin's own parameters (solver and
contacts, the arm, the rock table) are :mod:`workbench.twin`'s, which replays share.

Units live in the names; angles are radians; times are seconds in the config and integer
nanoseconds in the results.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from workbench.core import ConfigError, Interval, OneOf, validate_dataclass
from workbench.twin import STUDY_ROCKS, ArmConfig, PhysicsConfig, RockClass

__all__ = [
    "TERRAIN_CLASSES",
    "ApproachConfig",
    "CameraConfig",
    "CampaignConfig",
    "FtSensorConfig",
    "RockConfig",
    "SimConfig",
    "TerrainClass",
    "TerrainConfig",
]

TerrainClass = Literal["uphill", "flat", "downhill"]
TERRAIN_CLASSES: tuple[TerrainClass, ...] = ("uphill", "flat", "downhill")

_POS = Interval(float, 0, None, closed="neither")
_NONNEG = Interval(float, 0, None)
_FRACTION = Interval(float, 0, 1)


def _check_range(name: str, pair: tuple[float, float], low: float = 0.0) -> None:
    if not (low <= pair[0] <= pair[1]):
        raise ConfigError(f"{name!r} must be a (low, high) pair with {low} <= low <= high; got {pair!r}")


@dataclass(frozen=True)
class TerrainConfig:
    """The height-map terrain (10 x 10 m at 201 x 201 like TWIN.md's measured map).

    With the defaults the roughness is about +-4 cm and slopes have a median of about 4 degrees and a
    maximum of 13 to 18 degrees on the hill and pit flanks.

    ``roughness_m`` is the standard deviation of the fBm (Perlin octaves) component; hills and pits are
    Gaussian bumps with heights/depths and widths drawn from the given ranges, their centres within
    ``feature_extent_m`` of the map centre and at least ``feature_spacing_m`` apart.
    """

    size_m: float = 10.0
    n_grid: int = 201
    roughness_m: float = 0.02
    base_wavelength_m: float = 5.0
    octaves: int = 5
    persistence: float = 0.45
    n_hills: int = 2
    n_pits: int = 2
    hill_height_m: tuple[float, float] = (0.30, 0.35)
    pit_depth_m: tuple[float, float] = (0.20, 0.25)
    feature_sigma_m: tuple[float, float] = (0.9, 1.2)
    feature_extent_m: float = 2.8
    feature_spacing_m: float = 3.0

    def __post_init__(self) -> None:
        validate_dataclass(self, {
            "size_m": _POS, "n_grid": Interval(int, 16, 2049), "roughness_m": _NONNEG,
            "base_wavelength_m": _POS, "octaves": Interval(int, 1, 10), "persistence": _FRACTION,
            "n_hills": Interval(int, 0, 8), "n_pits": Interval(int, 0, 8), "feature_extent_m": _NONNEG,
            "feature_spacing_m": _NONNEG,
        }, prefix="terrain.")
        _check_range("terrain.hill_height_m", self.hill_height_m)
        _check_range("terrain.pit_depth_m", self.pit_depth_m)
        _check_range("terrain.feature_sigma_m", self.feature_sigma_m, low=1e-3)


@dataclass(frozen=True)
class RockConfig:
    """Rock shapes: a low-poly convex hull of ``n_points`` perturbed points, cut flat at ``flatten``
    radii below the centre, resized so the unscaled template has the volume of a sphere of diameter
    ``template_size_m`` (the study does not give its template size), then scaled per rock. One shape
    per rock and campaign seed. The implied density (table mass / scaled volume) must lie in
    ``density_range_kg_m3``: with the default 0.30 m it is 2210 to 2900 kg/m3. New rocks are
    spawned with a random yaw and up to ``spawn_tilt_rad`` of roll and pitch,
    ``spawn_clearance_m`` above the ground.
    """

    table: tuple[RockClass, ...] = STUDY_ROCKS
    template_size_m: float = 0.30
    n_points: tuple[int, int] = (12, 18)
    radial_jitter: float = 0.15
    flatten: float = 0.45
    density_range_kg_m3: tuple[float, float] = (1500.0, 4000.0)
    spawn_tilt_rad: float = 0.15
    spawn_clearance_m: float = 0.005

    def __post_init__(self) -> None:
        validate_dataclass(self, {
            "template_size_m": _POS, "radial_jitter": Interval(float, 0, 0.6),
            "flatten": Interval(float, 0.05, 1.0), "spawn_tilt_rad": Interval(float, 0, 0.8),
            "spawn_clearance_m": _NONNEG,
        }, prefix="rocks.")
        if not self.table:
            raise ConfigError("'rocks.table' must list at least one rock")
        names = [r.name for r in self.table]
        if len(set(names)) != len(names):
            raise ConfigError(f"'rocks.table' has duplicate rock names: {names!r}")
        if not (4 <= self.n_points[0] <= self.n_points[1] <= 64):
            raise ConfigError(f"'rocks.n_points' must be (low, high) with 4 <= low <= high <= 64; got "
                              f"{self.n_points!r}")
        _check_range("rocks.density_range_kg_m3", self.density_range_kg_m3, low=1.0)
        low, high = self.density_range_kg_m3
        for r in self.table:
            density = r.mass_kg / (self.template_volume_m3 * r.scale[0] * r.scale[1] * r.scale[2])
            if not low <= density <= high:
                raise ConfigError(
                    f"rock {r.name!r}: {r.mass_kg} kg at scale {r.scale} of a {self.template_size_m} m "
                    f"template implies {density:.0f} kg/m3, outside [{low:.0f}, {high:.0f}]; adjust "
                    "'rocks.template_size_m' or the rock's mass")

    @property
    def template_volume_m3(self) -> float:
        """Volume of the unscaled template: a sphere of diameter ``template_size_m``."""
        return math.pi / 6.0 * self.template_size_m**3

    def density_kg_m3(self, rock: RockClass) -> float:
        """Implied density of ``rock`` (table mass over scaled template volume)."""
        return rock.mass_kg / (self.template_volume_m3 * rock.scale[0] * rock.scale[1] * rock.scale[2])

    def rock(self, name: str) -> RockClass:
        for r in self.table:
            if r.name == name:
                return r
        raise ConfigError(f"unknown rock {name!r} (table has {', '.join(r.name for r in self.table)})")


@dataclass(frozen=True)
class ApproachConfig:
    """The teleoperated walk-up: the robot base moves ``distance_m`` at ``speed_m_s`` along the push
    heading and stops ``arm.reach_m`` behind the tool's start. The camera sits ``camera_forward_m``
    ahead of and ``camera_height_m`` above the base origin (on the ground), pitched down by
    ``camera_pitch_rad``. ``tf_rate_hz`` is the rate of ``/tf``."""

    distance_m: float = 2.0
    speed_m_s: float = 0.5
    camera_forward_m: float = 0.25
    camera_height_m: float = 0.75
    camera_pitch_rad: float = 0.65
    tf_rate_hz: float = 50.0

    def __post_init__(self) -> None:
        validate_dataclass(self, {
            "distance_m": _NONNEG, "speed_m_s": Interval(float, 0.01, 5), "camera_forward_m": Interval(
                float, -1, 1), "camera_height_m": Interval(float, 0.1, 3),
            "camera_pitch_rad": Interval(float, -0.2, 1.4), "tf_rate_hz": Interval(float, 1, 1000),
        }, prefix="approach.")


@dataclass(frozen=True)
class CameraConfig:
    """The stereo-like depth camera, simulated by ray casting.

    Pinhole intrinsics ``fx_px``, ``fy_px`` with the principal point at the image centre; frames at
    ``rate_hz`` during the approach. Depth noise is Gaussian with sigma_z = z^2 sigma_d / (f b)
    (``disparity_noise_px`` sigma_d, ``baseline_m`` b, ``fx_px`` f): the defaults give 2.5 mm at 1 m
    and 40 mm at 4 m, like a 640 px stereo camera with 0.08 px disparity noise, at a resolution
    (200 x 170) that ray-casts in milliseconds. The field of view (71 x 62 degrees; a RealSense D435
    sees 87 x 58) keeps the largest rock whole in view from the start of the approach: at 160 x 120
    (46 degrees vertically) its top left the image beyond about 1.5 m and its box (and volume) grew
    fivefold during the approach. Rays beyond ``max_range_m`` give NaN points (the
    cloud stays organised).
    """

    width: int = 200
    height: int = 170
    fx_px: float = 140.0
    fy_px: float = 140.0
    rate_hz: float = 5.0
    baseline_m: float = 0.05
    disparity_noise_px: float = 0.0175
    max_range_m: float = 6.0

    def __post_init__(self) -> None:
        validate_dataclass(self, {
            "width": Interval(int, 4, 4096), "height": Interval(int, 4, 4096), "fx_px": _POS,
            "fy_px": _POS, "rate_hz": Interval(float, 5, 10), "baseline_m": _POS,
            "disparity_noise_px": _NONNEG, "max_range_m": _POS,
        }, prefix="camera.")


@dataclass(frozen=True)
class FtSensorConfig:
    """The force-torque sensor at the tool: ``rate_hz`` samples, a constant bias, white Gaussian
    noise of the given standard deviations, and a clock offset added to the header stamps (the log
    time stays on the simulation clock)."""

    rate_hz: float = 500.0
    bias_force_n: tuple[float, float, float] = (0.8, -0.5, 1.2)
    bias_torque_nm: tuple[float, float, float] = (0.02, -0.01, 0.015)
    noise_force_n: float = 0.15
    noise_torque_nm: float = 0.005
    clock_offset_ns: int = 3_000_000

    def __post_init__(self) -> None:
        validate_dataclass(self, {
            "rate_hz": Interval(float, 10, 1000), "noise_force_n": _NONNEG, "noise_torque_nm": _NONNEG,
            "clock_offset_ns": Interval(int, -10**9, 10**9),
        }, prefix="ft.")


@dataclass(frozen=True)
class CampaignConfig:
    """How runs are drawn.

    Run ``i`` uses rock ``table[i % n_rocks]``; its terrain class comes from a deterministic schedule
    with the given ``proportions`` of uphill, flat and downhill pushes (default: equal thirds, so 90
    runs are 6 rocks x 3 classes x 5 repetitions, our reading of the study's 90 experiments). A
    push is uphill when the ground's slope along the push exceeds ``terrain_threshold_rad``,
    downhill below minus that, flat otherwise. ``start_time_ns`` is the first run's clock (never the
    wall clock: bags are byte-identical for a seed); run ``i`` starts ``i * run_spacing_s`` later.
    Rocks are placed within ``placement_extent_m`` of the map centre.
    """

    proportions: tuple[float, float, float] = (1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0)
    terrain_threshold_rad: float = 0.035
    class_margin_rad: float = 0.01
    heading_jitter_rad: float = 0.2
    placement_extent_m: float = 3.2
    start_time_ns: int = 1_700_000_000_000_000_000
    run_spacing_s: float = 600.0

    def __post_init__(self) -> None:
        validate_dataclass(self, {
            "terrain_threshold_rad": Interval(float, 0, 0.5), "class_margin_rad": Interval(float, 0, 0.2),
            "heading_jitter_rad": Interval(float, 0, 1.5), "placement_extent_m": _POS,
            "start_time_ns": Interval(int, 0, 2**62), "run_spacing_s": Interval(float, 60, 10**6),
        }, prefix="campaign.")
        if min(self.proportions) < 0 or sum(self.proportions) <= 0:
            raise ConfigError(f"'campaign.proportions' must be three non-negative weights with a positive "
                              f"sum (uphill, flat, downhill); got {self.proportions!r}")


@dataclass(frozen=True)
class SimConfig:
    """Everything one simulated campaign needs. ``format`` is only the default bag format."""

    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    rocks: RockConfig = field(default_factory=RockConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    arm: ArmConfig = field(default_factory=ArmConfig)
    approach: ApproachConfig = field(default_factory=ApproachConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    ft: FtSensorConfig = field(default_factory=FtSensorConfig)
    campaign: CampaignConfig = field(default_factory=CampaignConfig)
    format: str = "ros2-mcap"

    def __post_init__(self) -> None:
        validate_dataclass(self, {"format": OneOf(("ros1", "ros2-sqlite3", "ros2-mcap", "mcap"))})
