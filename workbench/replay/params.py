"""Twin parameters of a replay: one frozen dataclass loaded from TOML, hashed to key the results.

The twin's physics and arm are the simulator's own classes (:class:`~workbench.twin.PhysicsConfig`,
:class:`~workbench.twin.ArmConfig`) under the same names, as ``[replay.physics]`` and
``[replay.arm]`` tables; the nominal values are the simulator's defaults (but for a shorter settle
timeout and the drift test a cloud twin needs, :data:`NOMINAL_PHYSICS`) and the study's rock table,
so a replay of a simulated campaign with the nominal file is the self-consistency check. A calibrated
file is the same dataclass with fitted values (:func:`write_params`).

Deprecated: files written before the twin's parameters had one set of names keep them flat in
``[replay]`` (``mu``, ``kinetic_ratio``, ``tool_mu``, ``kp``, ``kv_n_s_m``, ``force_limit_n`` ...).
:func:`load_params` still reads them, warns (``FutureWarning``) and maps each to its name in
:data:`LEGACY_KEYS` (``kinetic_ratio`` becomes ``physics.mu_kinetic = kinetic_ratio * mu_static``);
write the file again with :func:`write_params` to upgrade it. The old names will stop being read.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from workbench.core import (
    ConfigError,
    Interval,
    config_from_mapping,
    config_hash,
    config_to_dict,
    read_config_file,
    validate_dataclass,
)
from workbench.store import write_text_atomic
from workbench.twin import STUDY_ROCKS, ArmConfig, PhysicsConfig

__all__ = [
    "CALIBRATABLE",
    "LEGACY_KEYS",
    "NOMINAL_PHYSICS",
    "NOMINAL_PRIORS",
    "NOMINAL_ROCK_MASSES",
    "NOMINAL_SIZE_CLASSES",
    "EnsemblePriors",
    "ReplayParams",
    "SizeClass",
    "calibration_names",
    "load_params",
    "load_priors",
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


NOMINAL_ROCK_MASSES: dict[str, float] = {r.name: r.mass_kg for r in STUDY_ROCKS}
"""The study's six boulders by label name (kg), from :data:`workbench.twin.STUDY_ROCKS`."""

_SIZE_CLASS_BOUNDS_M3: tuple[tuple[str, float], ...] = (
    ("rock5", 0.00028),
    ("rock4", 0.00042),
    ("rock3", 0.00095),
    ("rock2", 0.0023),
    ("rock1", 0.0066),
    ("rock0", 1.0e3),
)

NOMINAL_SIZE_CLASSES: tuple[SizeClass, ...] = tuple(
    SizeClass(bound, NOMINAL_ROCK_MASSES[name]) for name, bound in _SIZE_CLASS_BOUNDS_M3
)
"""Volume classes of the study's rocks, each with its rock's mass: the class bounds lie halfway
(geometrically) between the simulated rocks' hull volumes (0.23, 0.35, 0.51, 1.8, 3.1 and 14 litres)."""

NOMINAL_PHYSICS = PhysicsConfig(settle_timeout_s=3.0, settle_drift_m=0.0005)
"""The simulator's physics with a cloud twin's settling: a 3 s timeout, and rest also when the rock
stays within 0.5 mm (a hull closed down to the ground has a flat face that can chatter in place on
the plane; 10 of 90 demo twins never met the speed test)."""

CALIBRATABLE: dict[str, tuple[float, float]] = {
    "physics.mu_static": (0.05, 1.5),
    "physics.mu_kinetic": (0.0, 1.5),
    "physics.tool_mu": (0.0, 1.0),
    "arm.kp_n_m": (100.0, 5000.0),
    "mass_scale": (0.3, 3.0),
}
"""Parameters ``--calibrate`` may fit, with their default bounds. Fitting ``physics.mu_static``
alone carries ``physics.mu_kinetic`` along in proportion (see :meth:`ReplayParams.with_values`)."""

LEGACY_KEYS: dict[str, str] = {
    "mu": "physics.mu_static",
    "tool_mu": "physics.tool_mu",
    "timestep_s": "physics.timestep_s",
    "impratio": "physics.impratio",
    "settle_timeout_s": "physics.settle_timeout_s",
    "settle_drift_m": "physics.settle_drift_m",
    "kp": "arm.kp_n_m",
    "kv_n_s_m": "arm.kv_n_s_m",
    "hold_kp_n_m": "arm.hold_kp_n_m",
    "hold_kv_n_s_m": "arm.hold_kv_n_s_m",
    "tool_mass_kg": "arm.tool_mass_kg",
    "tool_radius_m": "arm.tool_radius_m",
    "force_limit_n": "arm.force_limit_n",
    "moved_threshold_m": "arm.moved_threshold_m",
}
"""Deprecated flat ``[replay]`` keys (and ``--param`` names) and their one name; the old
``kinetic_ratio`` is read as ``physics.mu_kinetic = kinetic_ratio * physics.mu_static``."""

_LEGACY_KINETIC_RATIO = "kinetic_ratio"


@dataclass(frozen=True)
class ReplayParams:
    """Everything a twin takes that the log does not show. Units in the names.

    The twin: ``physics`` (:class:`~workbench.twin.PhysicsConfig`: solver, rock-ground friction
    ``mu_static`` / ``mu_kinetic`` switched with hysteresis, tool-rock ``tool_mu``, settling; nominal
    :data:`NOMINAL_PHYSICS`) and ``arm`` (:class:`~workbench.twin.ArmConfig`: push-axis stiffness
    ``kp_n_m`` and damping, force cap ``force_limit_n``, the tool, the predetermined push replayed
    when the log has no end-effector poses, and ``moved_threshold_m``: the twin's rock moved when it
    travels farther). ``mass_scale`` multiplies the rock mass (1: as labelled). Build variants with
    :meth:`with_values` or ``dataclasses.replace(NOMINAL_PHYSICS, ...)``: a bare ``PhysicsConfig()``
    has the simulator's settling, not a replay's.

    Twin from the cloud: ground points within ``ground_radius_m`` (horizontally) of the target rock's
    centre, outside ``ground_gap_m`` of its points, define the local plane; a rock with no label
    gets the mass of the first ``size_classes`` entry its estimated volume fits in; with
    ``mass_from_truth`` a simulated run's truth sidecar stands in for a person's rock label.
    ``rock_masses`` maps rock label names to kg. A cloud twin's rock settles before the push.

    Push: ``saturation_fraction`` of the force limit marks logged samples where the arm was held at
    its cap (the command is then pushed ``saturation_lead_m`` ahead of the tool).

    Comparison: tare on the first ``tare_s`` of the push window; onset at the first sample above
    ``max(onset_min_n, onset_k_sigma * noise)``; lag searched within ``+-lag_max_s`` at the twin's
    step; a 50 ms (``smooth_s``) moving average.
    """

    physics: PhysicsConfig = dataclasses.field(default_factory=lambda: NOMINAL_PHYSICS)
    arm: ArmConfig = dataclasses.field(default_factory=ArmConfig)
    mass_scale: float = 1.0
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

    def __post_init__(self) -> None:
        validate_dataclass(
            self,
            {
                "mass_scale": _POS,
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

    def mass_for_volume(self, volume_m3: float) -> float:
        """Mass (kg) of the size class ``volume_m3`` falls in (the largest class beyond the table)."""
        for c in self.size_classes:
            if volume_m3 <= c.max_volume_m3:
                return c.mass_kg
        return self.size_classes[-1].mass_kg

    def value(self, name: str) -> float:
        """The value of a parameter by its dotted name (``physics.mu_static``, ``mass_scale``)."""
        group, _, key = name.rpartition(".")
        return float(getattr(getattr(self, group) if group else self, key))

    def with_values(self, values: Mapping[str, float]) -> ReplayParams:
        """A copy with the named calibratable parameters (:data:`CALIBRATABLE`) replaced.

        A new ``physics.mu_static`` without a new ``physics.mu_kinetic`` keeps their ratio (a fit of
        the friction level); a kinetic coefficient above the static one is cut down to it."""
        unknown = sorted(set(values) - set(CALIBRATABLE))
        if unknown:
            raise ConfigError(f"cannot set parameter {unknown[0]!r}; choose from {', '.join(CALIBRATABLE)}")
        groups: dict[str, dict[str, Any]] = {"": {}, "physics": {}, "arm": {}}
        for name, v in values.items():
            group, _, key = name.rpartition(".")
            groups[group][key] = float(v)
        phys, p = groups["physics"], self.physics
        if "mu_static" in phys and "mu_kinetic" not in phys:
            phys["mu_kinetic"] = phys["mu_static"] * (p.mu_kinetic / p.mu_static if p.mu_static > 0 else 1.0)
        if "mu_kinetic" in phys:
            phys["mu_kinetic"] = min(phys["mu_kinetic"], phys.get("mu_static", p.mu_static))
        return dataclasses.replace(
            self,
            physics=dataclasses.replace(p, **phys),
            arm=dataclasses.replace(self.arm, **groups["arm"]),
            **groups[""],
        )


@dataclass(frozen=True)
class EnsemblePriors:
    """What an ensemble replay (``--ensemble K``) draws each twin's uncertain inputs from.

    Friction: the static and kinetic coefficients are multiplied by one factor
    ``exp(N(0, mu_sigma))`` (lognormal, median 1: the nominal or calibrated values; 0.12 is a 12 %
    spread, the scatter of repeated friction measurements of one rock on one ground). Mass: a factor
    ``exp(N(0, mass_sigma))`` for a weighed mass (label or truth sidecar: 10 %, a field scale and the
    rock's wet or dry state) and ``exp(N(0, size_class_mass_sigma))`` for a mass guessed from the
    volume's size class (30 %: the classes' masses are a factor 1.5 to 4 apart).

    Initial pose. Cloud twin: the rock's centre is shifted in the ground plane by
    ``N(0, cloud_position_sigma_m)`` per axis (TWIN.md: a hull of the visible points puts the centre
    within about 2 cm; 1 cm is about a fifth of the 5 cm perception voxel) and turned about the
    ground normal by ``N(0, cloud_yaw_sigma_rad)``, then settled. Truth twin: the sidecar stores the
    simulator's pose to the last digit (JSON round-trips a float exactly), so what remains is the
    solver's own uncertainty: ``truth_position_sigma_m`` (1 um) and ``truth_yaw_sigma_rad`` (1e-5 rad)
    stand for the warm start and contact state a restart does not reproduce (issue 8: a twin started
    1e-12 off drifts apart from a sliding push by 1 N within 2 s)."""

    mu_sigma: float = 0.12
    mass_sigma: float = 0.10
    size_class_mass_sigma: float = 0.30
    cloud_position_sigma_m: float = 0.01
    cloud_yaw_sigma_rad: float = 0.10
    truth_position_sigma_m: float = 1e-6
    truth_yaw_sigma_rad: float = 1e-5

    def __post_init__(self) -> None:
        validate_dataclass(self, {f.name: _NONNEG for f in dataclasses.fields(self)}, prefix="ensemble.")


NOMINAL_PRIORS = EnsemblePriors()
"""The priors ``--ensemble`` uses (see :class:`EnsemblePriors` for each value's reason)."""


def calibration_names(names: Iterable[str]) -> tuple[str, ...]:
    """``names`` as :data:`CALIBRATABLE` names, in order and without repeats; the deprecated old
    names (``mu``, ``tool_mu``, ``kp``) are mapped with a ``FutureWarning``."""
    out = []
    for name in names:
        if name == _LEGACY_KINETIC_RATIO:
            raise ConfigError("'kinetic_ratio' is no longer a parameter; calibrate 'physics.mu_kinetic'")
        if name in LEGACY_KEYS and name not in CALIBRATABLE:
            warnings.warn(f"parameter {name!r} is now called {LEGACY_KEYS[name]!r}", FutureWarning,
                          stacklevel=2)
            name = LEGACY_KEYS[name]
        if name not in CALIBRATABLE:
            raise ConfigError(f"cannot calibrate {name!r}; choose from {', '.join(CALIBRATABLE)}")
        out.append(name)
    return tuple(dict.fromkeys(out))


def _replay_table(path: Path) -> dict[str, Any]:
    """The ``[replay]`` table of a TOML file ({} when it has none)."""
    doc = read_config_file(path)
    table = doc.get("replay", {})
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: [replay] must be a table")
    return table


def _number(table: Mapping[str, Any], key: str, default: float, where: str) -> float:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where}: 'replay.{key}' must be a number; got {value!r}")
    return float(value)


def _upgrade_legacy(table: dict[str, Any], where: str) -> dict[str, Any]:
    """``table`` with the deprecated flat keys moved to their one name (see :data:`LEGACY_KEYS`)."""
    old = sorted(k for k in table if k in LEGACY_KEYS or k == _LEGACY_KINETIC_RATIO)
    if not old:
        return table
    warnings.warn(
        f"{where}: [replay] uses the old parameter names {', '.join(old)}; they are read as "
        f"{', '.join(LEGACY_KEYS.get(k, 'physics.mu_kinetic') for k in old)}. Write the file again "
        "(workbench.replay.write_params) or rename the keys: the old names will stop being read",
        FutureWarning,
        stacklevel=3,
    )
    out = {k: v for k, v in table.items() if k not in old}
    groups: dict[str, dict[str, Any]] = {}
    for group in ("physics", "arm"):
        sub = out.get(group, {})
        if not isinstance(sub, Mapping):
            raise ConfigError(f"{where}: 'replay.{group}' must be a table")
        groups[group] = out[group] = dict(sub)
    for key in old:
        if key == _LEGACY_KINETIC_RATIO:
            continue
        group, _, name = LEGACY_KEYS[key].partition(".")
        if name in groups[group]:
            raise ConfigError(f"{where}: both 'replay.{key}' (old name) and 'replay.{group}.{name}' are set")
        groups[group][name] = table[key]
    if ("mu" in table or _LEGACY_KINETIC_RATIO in table) and "mu_kinetic" not in groups["physics"]:
        mu = _number(groups["physics"], "mu_static", NOMINAL_PHYSICS.mu_static, where)
        ratio = _number(table, _LEGACY_KINETIC_RATIO, NOMINAL_PHYSICS.mu_kinetic / NOMINAL_PHYSICS.mu_static,
                        where)
        groups["physics"]["mu_kinetic"] = mu * ratio
    return out


def load_params(path: Path | None) -> ReplayParams:
    """The ``[replay]`` section of a TOML file (the nominal values when ``path`` is None).

    A ``[replay.physics]`` or ``[replay.arm]`` table overrides the nominal twin key by key. Files with
    the deprecated flat names are read too (see the module's docstring), with a ``FutureWarning``."""
    if path is None:
        return ReplayParams()
    where = str(path)
    table = _upgrade_legacy(_replay_table(path), where)
    table.pop("ensemble", None)  # the ensemble's priors: load_priors
    nominal = ReplayParams()
    for group in ("physics", "arm"):
        sub = table.get(group)
        if isinstance(sub, Mapping):
            table[group] = {**config_to_dict(getattr(nominal, group)), **sub}
    return config_from_mapping(ReplayParams, table, where=where, prefix="replay.")


def load_priors(path: Path | None) -> EnsemblePriors:
    """The ``[replay.ensemble]`` table of a TOML file (:class:`EnsemblePriors`; the nominal priors
    when ``path`` is None or the file has no such table). A calibration writes it with the friction
    spread that carries the posterior's uncertainty."""
    if path is None:
        return NOMINAL_PRIORS
    table = _replay_table(path).get("ensemble")
    if table is None:
        return NOMINAL_PRIORS
    if not isinstance(table, Mapping):
        raise ConfigError(f"{path}: 'replay.ensemble' must be a table")
    return config_from_mapping(EnsemblePriors, {**config_to_dict(NOMINAL_PRIORS), **table}, where=str(path),
                               prefix="replay.ensemble.")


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
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {value!r}")


def write_params(params: ReplayParams, path: Path, comment: str = "",
                 priors: EnsemblePriors | None = None) -> Path:
    """Write ``params`` as a ``[replay]`` TOML file that :func:`load_params` reads back equal (and
    ``priors``, when given, as ``[replay.ensemble]``, which :func:`load_priors` reads back)."""
    lines = [f"# {line}" for line in comment.splitlines()] + ["[replay]"]
    tables: list[str] = []
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        if isinstance(value, PhysicsConfig | ArmConfig):
            tables += ["", f"[replay.{f.name}]"] + [
                f"{g.name} = {_toml_value(getattr(value, g.name))}" for g in dataclasses.fields(value)
            ]
        elif f.name == "rock_masses":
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
    if priors is not None:
        tables += ["", "[replay.ensemble]"] + [
            f"{g.name} = {_toml_value(float(getattr(priors, g.name)))}" for g in dataclasses.fields(priors)
        ]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, "\n".join(lines + tables) + "\n")
    return path
