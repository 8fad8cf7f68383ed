"""Twin parameters of a replay: one frozen dataclass loaded from TOML, hashed to key the results.

The nominal values are the simulator's defaults (``workbench.sim.PhysicsConfig`` / ``ArmConfig``)
and the study's rock table, so a replay of a simulated campaign with the nominal file is the
self-consistency check. A calibrated file is the same dataclass with fitted values
(:func:`write_params`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from workbench.core import ConfigError, Interval, config_hash, load_config, validate_dataclass

__all__ = [
    "CALIBRATABLE",
    "NOMINAL_ROCK_MASSES",
    "NOMINAL_SIZE_CLASSES",
    "ReplayParams",
    "SizeClass",
    "load_params",
    "params_hash",
    "write_params",
]

_POS = Interval(float, 0, None, closed="neither")
_NONNEG = Interval(float, 0, None)


@dataclass(frozen=True)
class SizeClass:
    """Rocks whose estimated volume is at most ``max_volume_m3`` weigh ``mass_kg``."""

    max_volume_m3: float
    mass_kg: float

    def __post_init__(self) -> None:
        validate_dataclass(self, {"max_volume_m3": _POS, "mass_kg": _POS}, prefix="size_classes.")


NOMINAL_ROCK_MASSES: dict[str, float] = {
    "rock0": 37.75,
    "rock1": 8.85,
    "rock2": 5.12,
    "rock3": 1.20,
    "rock4": 0.78,
    "rock5": 0.5,
}
"""The study's six boulders by label name (kg)."""

NOMINAL_SIZE_CLASSES: tuple[SizeClass, ...] = (
    SizeClass(0.00028, 0.5),
    SizeClass(0.00042, 0.78),
    SizeClass(0.00095, 1.20),
    SizeClass(0.0023, 5.12),
    SizeClass(0.0066, 8.85),
    SizeClass(1.0e3, 37.75),
)
"""Volume classes of the study's rocks: the class bounds lie halfway (geometrically) between the
simulated rocks' hull volumes (0.23, 0.35, 0.51, 1.8, 3.1 and 14 litres)."""

CALIBRATABLE: dict[str, tuple[float, float]] = {
    "mu": (0.05, 1.5),
    "kinetic_ratio": (0.3, 1.0),
    "tool_mu": (0.0, 1.0),
    "kp": (100.0, 5000.0),
    "mass_scale": (0.3, 3.0),
}
"""Parameters ``--calibrate`` may fit, with their default bounds."""


@dataclass(frozen=True)
class ReplayParams:
    """Everything a twin takes that the log does not show. Units in the names.

    Physics (nominal = the simulator's defaults): ``mu`` static rock-ground friction, kinetic
    friction ``kinetic_ratio * mu`` (friction switches with hysteresis, TWIN.md); ``tool_mu`` tool-rock
    friction; ``kp`` the arm's push-axis stiffness in N/m (``kv_n_s_m`` its damping);
    ``force_limit_n`` the arm's force cap; ``timestep_s`` the solver step; ``mass_scale`` multiplies
    the rock mass (1: as labelled).

    Twin from the cloud: ground points within ``ground_radius_m`` (horizontally) of the target rock's
    centre, outside ``ground_gap_m`` of its points, define the local plane; a rock with no label
    gets the mass of the first ``size_classes`` entry its estimated volume fits in; with
    ``mass_from_truth`` a simulated run's truth sidecar stands in for a person's rock label.
    ``rock_masses`` maps rock label names to kg. A cloud twin's rock settles before the push (at most
    ``settle_timeout_s``): it counts as at rest when its speeds stay low or when it stays within
    ``settle_drift_m`` for 0.5 s (a hull closed down to the ground has a flat face that can chatter in
    place on the plane; 10 of 90 demo twins never met the speed test).

    Push: ``saturation_fraction`` of the force limit marks logged samples where the arm was held at
    its cap (the command is then pushed ``saturation_lead_m`` ahead of the tool).

    Comparison: tare on the first ``tare_s`` of the push window; onset at the first sample above
    ``max(onset_min_n, onset_k_sigma * noise)``; lag searched within ``+-lag_max_s`` at the twin's
    step; a 50 ms (``smooth_s``) moving average; moved when the rock travels more than
    ``moved_threshold_m``.
    """

    mu: float = 0.4
    kinetic_ratio: float = 0.3 / 0.4
    tool_mu: float = 0.2
    kp: float = 1000.0
    kv_n_s_m: float = 20.0
    hold_kp_n_m: float = 20000.0
    hold_kv_n_s_m: float = 300.0
    tool_mass_kg: float = 0.3
    tool_radius_m: float = 0.025
    force_limit_n: float = 20.0
    timestep_s: float = 0.001
    impratio: float = 10.0
    mass_scale: float = 1.0
    settle_timeout_s: float = 3.0
    settle_drift_m: float = 0.0005
    ground_radius_m: float = 0.6
    ground_gap_m: float = 0.03
    min_ground_points: int = 30
    min_rock_points: int = 20
    rock_masses: dict[str, float] = dataclasses.field(default_factory=lambda: dict(NOMINAL_ROCK_MASSES))
    size_classes: tuple[SizeClass, ...] = NOMINAL_SIZE_CLASSES
    mass_from_truth: bool = True
    saturation_fraction: float = 0.95
    saturation_lead_m: float = 0.02
    command_smooth_s: float = 0.05
    tare_s: float = 0.3
    onset_min_n: float = 0.5
    onset_k_sigma: float = 4.0
    lag_max_s: float = 0.02
    smooth_s: float = 0.05
    moved_threshold_m: float = 0.05

    def __post_init__(self) -> None:
        validate_dataclass(
            self,
            {
                "mu": Interval(float, 0, 3),
                "kinetic_ratio": Interval(float, 0, 1, closed="right"),
                "tool_mu": Interval(float, 0, 3),
                "kp": _POS,
                "kv_n_s_m": _NONNEG,
                "hold_kp_n_m": _POS,
                "hold_kv_n_s_m": _NONNEG,
                "tool_mass_kg": _POS,
                "tool_radius_m": Interval(float, 0.002, 0.2),
                "force_limit_n": _POS,
                "timestep_s": Interval(float, 1e-4, 0.005),
                "impratio": Interval(float, 1, 100),
                "mass_scale": _POS,
                "settle_timeout_s": _POS,
                "settle_drift_m": _NONNEG,
                "ground_radius_m": _POS,
                "ground_gap_m": _NONNEG,
                "min_ground_points": Interval(int, 3, None),
                "min_rock_points": Interval(int, 4, None),
                "saturation_fraction": Interval(float, 0, 1),
                "saturation_lead_m": _NONNEG,
                "command_smooth_s": _NONNEG,
                "tare_s": _POS,
                "onset_min_n": _POS,
                "onset_k_sigma": _POS,
                "lag_max_s": _NONNEG,
                "smooth_s": _POS,
                "moved_threshold_m": _POS,
            },
            prefix="replay.",
        )
        for name, mass in self.rock_masses.items():
            if not (isinstance(mass, float | int) and mass > 0 and math.isfinite(mass)):
                raise ConfigError(f"'replay.rock_masses.{name}' must be a positive mass in kg; got {mass!r}")
        bounds = [c.max_volume_m3 for c in self.size_classes]
        if not bounds or bounds != sorted(bounds):
            raise ConfigError(
                "'replay.size_classes' must list at least one class, by increasing "
                f"max_volume_m3; got {bounds!r}"
            )

    @property
    def mu_kinetic(self) -> float:
        return self.mu * self.kinetic_ratio

    def mass_for_volume(self, volume_m3: float) -> float:
        """Mass (kg) of the size class ``volume_m3`` falls in (the largest class beyond the table)."""
        for c in self.size_classes:
            if volume_m3 <= c.max_volume_m3:
                return c.mass_kg
        return self.size_classes[-1].mass_kg

    def with_values(self, values: dict[str, float]) -> ReplayParams:
        """A copy with the named (calibratable) parameters replaced."""
        unknown = sorted(set(values) - set(CALIBRATABLE))
        if unknown:
            raise ConfigError(f"cannot set parameter {unknown[0]!r}; choose from {', '.join(CALIBRATABLE)}")
        changes: dict[str, Any] = {k: float(v) for k, v in values.items()}
        return dataclasses.replace(self, **changes)


def load_params(path: Path | None) -> ReplayParams:
    """The ``[replay]`` section of a TOML file (the nominal values when ``path`` is None)."""
    return load_config(ReplayParams, path, section="replay")


def params_hash(params: ReplayParams) -> str:
    """16 hex digits keying a parameter file's results in the store."""
    return config_hash(params)


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    raise TypeError(f"no TOML form for {value!r}")


def write_params(params: ReplayParams, path: Path, comment: str = "") -> Path:
    """Write ``params`` as a ``[replay]`` TOML file that :func:`load_params` reads back equal."""
    lines = [f"# {line}" for line in comment.splitlines()] + ["[replay]"]
    tables: list[str] = []
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        if f.name == "rock_masses":
            tables += ["", "[replay.rock_masses]"] + [
                f"{k} = {_toml_value(float(v))}" for k, v in value.items()
            ]
        elif f.name == "size_classes":
            for c in value:
                tables += [
                    "",
                    "[[replay.size_classes]]",
                    f"max_volume_m3 = {_toml_value(c.max_volume_m3)}",
                    f"mass_kg = {_toml_value(c.mass_kg)}",
                ]
        else:
            lines.append(f"{f.name} = {_toml_value(value)}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("\n".join(lines + tables) + "\n", encoding="utf-8")
    tmp.replace(path)
    return path
