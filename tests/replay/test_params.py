"""Replay parameter files: nominal values, TOML round trip, hashes, declared ranges."""

from __future__ import annotations

from pathlib import Path

import pytest

from workbench.core import ConfigError
from workbench.replay import ReplayParams, load_params, params_hash, write_params


def test_the_nominal_parameters_are_the_simulators_defaults() -> None:
    p = load_params(None)
    assert (p.mu, p.mu_kinetic, p.tool_mu, p.kp) == pytest.approx((0.4, 0.3, 0.2, 1000.0))


def test_a_written_parameter_file_reads_back_equal(tmp_path: Path) -> None:
    p = ReplayParams().with_values({"mu": 0.42, "kp": 1200.0})
    back = load_params(write_params(p, tmp_path / "cal.toml", comment="test"))
    assert back == p
    assert params_hash(back) == params_hash(p)
    assert params_hash(p) != params_hash(ReplayParams())


def test_out_of_range_values_name_the_parameter() -> None:
    with pytest.raises(ConfigError, match=r"replay\.mu"):
        ReplayParams(mu=-1.0)


def test_only_calibratable_parameters_can_be_replaced() -> None:
    with pytest.raises(ConfigError, match="timestep_s"):
        ReplayParams().with_values({"timestep_s": 0.002})
