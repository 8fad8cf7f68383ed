"""Simulation parameters: defaults from the study, ranges checked with a clear message."""

from __future__ import annotations

from pathlib import Path

import pytest

from workbench.core import ConfigError, load_config
from workbench.sim import CameraConfig, RockConfig, SimConfig
from workbench.twin import STUDY_ROCKS


def test_defaults_follow_the_study_and_twin_facts() -> None:
    cfg = SimConfig()
    assert [(r.scale, r.mass_kg) for r in cfg.rocks.table] == [
        ((1.0, 1.0, 1.0), 37.75), ((0.6, 0.6, 0.6), 8.85), ((0.5, 0.5, 0.5), 5.12),
        ((0.3, 0.3, 0.4), 1.20), ((0.25, 0.25, 0.4), 0.78), ((0.2, 0.2, 0.4), 0.5)]
    assert cfg.arm.force_limit_n == 20.0
    assert cfg.physics.timestep_s == 0.001
    assert cfg.physics.impratio == 10.0
    assert 800.0 <= cfg.arm.kp_n_m <= 1500.0
    assert cfg.ft.rate_hz == 500.0
    assert 5.0 <= cfg.camera.rate_hz <= 10.0


def test_out_of_range_values_name_the_parameter() -> None:
    with pytest.raises(ConfigError, match=r"'camera.rate_hz' must be a float in \[5, 10\]; got 30.0"):
        CameraConfig(rate_hz=30.0)


def test_a_template_size_that_makes_rocks_too_dense_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"rock 'rock0'.*kg/m3.*template_size_m"):
        RockConfig(template_size_m=0.2)
    with pytest.raises(ConfigError, match="duplicate"):
        RockConfig(table=(STUDY_ROCKS[0], STUDY_ROCKS[0]))


def test_the_config_loads_from_toml_with_nested_tables(tmp_path: Path) -> None:
    path = tmp_path / "sim.toml"
    path.write_text("""
[sim.physics]
mu_static = 0.7
mu_kinetic = 0.55
[sim.arm]
force_limit_n = 25.0
[[sim.rocks.table]]
name = "pebble"
scale = [0.2, 0.2, 0.2]
mass_kg = 0.3
""", encoding="utf-8")
    cfg = load_config(SimConfig, path, section="sim")
    assert cfg.physics.mu_static == 0.7
    assert cfg.arm.force_limit_n == 25.0
    assert [r.name for r in cfg.rocks.table] == ["pebble"]
    assert cfg.camera == CameraConfig()
