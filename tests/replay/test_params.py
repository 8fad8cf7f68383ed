"""Replay parameter files: the simulator's names and nominal values, TOML round trip, hashes,
declared ranges, and files with the old names still read."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from workbench.core import ConfigError
from workbench.replay import (
    NOMINAL_PHYSICS,
    NOMINAL_ROCK_MASSES,
    NOMINAL_SIZE_CLASSES,
    ReplayParams,
    calibration_names,
    load_params,
    params_hash,
    write_params,
)
from workbench.twin import STUDY_ROCKS, ArmConfig, PhysicsConfig

# What workbench replay --calibrate wrote before the twin's parameters had one set of names
# (mu 0.42, kinetic_ratio 0.8, kp 1200; the rest nominal; rock masses and size classes left out).
OLD_FILE = """# calibrated by workbench replay --calibrate on 8 runs
[replay]
mu = 0.42
kinetic_ratio = 0.8
tool_mu = 0.2
kp = 1200.0
kv_n_s_m = 20.0
hold_kp_n_m = 20000.0
hold_kv_n_s_m = 300.0
tool_mass_kg = 0.3
tool_radius_m = 0.025
force_limit_n = 20.0
timestep_s = 0.001
impratio = 10.0
mass_scale = 1.0
settle_timeout_s = 3.0
settle_drift_m = 0.0005
ground_radius_m = 0.6
ground_gap_m = 0.03
min_ground_points = 30
min_rock_points = 20
mass_from_truth = true
saturation_fraction = 0.95
saturation_lead_m = 0.02
command_smooth_s = 0.05
tare_s = 0.3
onset_min_n = 0.5
onset_k_sigma = 4.0
lag_max_s = 0.02
smooth_s = 0.05
moved_threshold_m = 0.05
"""


def test_the_nominal_parameters_are_the_simulators_defaults() -> None:
    p = load_params(None)
    assert p.arm == ArmConfig()
    sim = PhysicsConfig()
    assert p.physics == dataclasses.replace(sim, settle_timeout_s=3.0, settle_drift_m=0.0005)
    assert (p.physics.mu_static, p.physics.mu_kinetic, p.physics.tool_mu) == (0.4, 0.3, 0.2)
    assert p.arm.kp_n_m == 1000.0


def test_rock_masses_are_the_study_tables() -> None:
    masses = {r.name: r.mass_kg for r in STUDY_ROCKS}
    assert masses == NOMINAL_ROCK_MASSES == ReplayParams().rock_masses
    assert sorted(c.mass_kg for c in NOMINAL_SIZE_CLASSES) == sorted(masses.values())


def test_a_written_parameter_file_reads_back_equal(tmp_path: Path) -> None:
    p = ReplayParams().with_values({"physics.mu_static": 0.42, "arm.kp_n_m": 1200.0})
    path = write_params(p, tmp_path / "cal.toml", comment="test")
    text = path.read_text()
    assert "[replay.physics]\n" in text
    assert "mu_static = 0.42\n" in text
    assert "kp_n_m = 1200.0\n" in text
    back = load_params(path)
    assert back == p
    assert params_hash(back) == params_hash(p)
    assert params_hash(p) != params_hash(ReplayParams())


def test_a_partial_physics_table_keeps_the_replays_nominal_settling(tmp_path: Path) -> None:
    path = tmp_path / "p.toml"
    path.write_text("[replay.physics]\nmu_static = 0.5\n[replay.arm]\nforce_limit_n = 30.0\n")
    p = load_params(path)
    assert p.physics == dataclasses.replace(NOMINAL_PHYSICS, mu_static=0.5)
    assert p.arm == ArmConfig(force_limit_n=30.0)


def test_a_file_with_the_old_names_still_loads_with_a_warning(tmp_path: Path) -> None:
    path = tmp_path / "old.toml"
    path.write_text(OLD_FILE)
    with pytest.warns(FutureWarning, match=r"old parameter names .*kinetic_ratio.*kp.*mu"):
        p = load_params(path)
    assert p.physics.mu_static == 0.42
    assert p.physics.mu_kinetic == 0.42 * 0.8  # mu_kinetic was kinetic_ratio * mu
    assert p.arm.kp_n_m == 1200.0
    expected = ReplayParams().with_values({"physics.mu_static": 0.42, "physics.mu_kinetic": 0.42 * 0.8,
                                           "arm.kp_n_m": 1200.0})
    assert p == expected
    # written again, the file has the new names only and reads back without a warning
    again = write_params(p, tmp_path / "new.toml")
    assert "kinetic_ratio" not in again.read_text()
    assert load_params(again) == p


def test_an_old_mu_alone_keeps_the_old_kinetic_ratio(tmp_path: Path) -> None:
    path = tmp_path / "old.toml"
    path.write_text("[replay]\nmu = 0.6\n")
    with pytest.warns(FutureWarning):
        p = load_params(path)
    assert p.physics.mu_kinetic == pytest.approx(0.45)


def test_an_old_and_a_new_name_for_one_parameter_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "both.toml"
    path.write_text("[replay]\nkp = 900.0\n[replay.arm]\nkp_n_m = 1100.0\n")
    with pytest.warns(FutureWarning), pytest.raises(ConfigError, match=r"replay\.kp.*replay\.arm\.kp_n_m"):
        load_params(path)


def test_out_of_range_values_name_the_parameter(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[replay.physics]\nmu_static = -1.0\n")
    with pytest.raises(ConfigError, match=r"physics\.mu_static"):
        load_params(path)
    with pytest.raises(ConfigError, match=r"replay\.tare_s"):
        ReplayParams(tare_s=-1.0)


def test_only_calibratable_parameters_can_be_replaced() -> None:
    with pytest.raises(ConfigError, match=r"physics\.timestep_s"):
        ReplayParams().with_values({"physics.timestep_s": 0.002})


def test_a_new_static_friction_carries_the_kinetic_one_along() -> None:
    p = ReplayParams().with_values({"physics.mu_static": 0.8})
    assert p.physics.mu_kinetic == pytest.approx(0.6)
    both = ReplayParams().with_values({"physics.mu_static": 0.5, "physics.mu_kinetic": 0.7})
    assert both.physics.mu_kinetic == 0.5  # never above the static coefficient


def test_old_calibration_names_are_mapped_with_a_warning() -> None:
    with pytest.warns(FutureWarning) as record:
        assert calibration_names(["mu", "physics.mu_static", "kp"]) == ("physics.mu_static", "arm.kp_n_m")
    assert [str(w.message) for w in record] == ["parameter 'mu' is now called 'physics.mu_static'",
                                                "parameter 'kp' is now called 'arm.kp_n_m'"]
    with pytest.raises(ConfigError, match=r"physics\.mu_kinetic"):
        calibration_names(["kinetic_ratio"])
