"""Fixtures for the simulator tests: one simulated experiment shared by the slow-ish tests."""

from __future__ import annotations

import pytest

from workbench.sim import ExperimentResult, SimConfig, simulate_experiment

SEED = 3
INDEX = 4  # rock4 (0.78 kg), an uphill push that moves the rock


@pytest.fixture(scope="session")
def sim_seed() -> int:
    """The seed of the shared experiment's campaign."""
    return SEED


@pytest.fixture(scope="session")
def sim_config() -> SimConfig:
    return SimConfig()


@pytest.fixture(scope="session")
def experiment(sim_config: SimConfig) -> ExperimentResult:
    """One run of the default campaign (about a second)."""
    return simulate_experiment(sim_config, SEED, INDEX)
