"""The twin's parameters: the study's rock table, ranges checked with a clear message."""

from __future__ import annotations

import pytest

from workbench.core import ConfigError
from workbench.twin import STUDY_ROCKS, ArmConfig, PhysicsConfig, RockClass


def test_the_rock_table_is_the_studys_six_boulders() -> None:
    assert [(r.name, r.mass_kg) for r in STUDY_ROCKS] == [
        ("rock0", 37.75), ("rock1", 8.85), ("rock2", 5.12), ("rock3", 1.20), ("rock4", 0.78), ("rock5", 0.5)]


def test_out_of_range_values_name_the_parameter() -> None:
    with pytest.raises(ConfigError, match=r"'arm\.force_limit_n'"):
        ArmConfig(force_limit_n=-1.0)
    with pytest.raises(ConfigError, match=r"mu_kinetic"):
        PhysicsConfig(mu_static=0.5, mu_kinetic=0.6)
    with pytest.raises(ConfigError, match="identifier"):
        RockClass("rock 1", (1.0, 1.0, 1.0), 1.0)
