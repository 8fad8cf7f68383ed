"""Fixtures of the cluster tests: a small simulated campaign, its local ingest, and real Dask
schedulers and workers started as subprocesses on loopback (stopped by finalizers)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from daskprocs import DaskProcesses, start_dask, workbench

from workbench.app.simulate import simulate
from workbench.sim import SimConfig

N_BAGS = 3


@pytest.fixture(scope="session")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three simulated pushes (ROS 2 MCAP, seed 7), about 12 MB each."""
    bags = tmp_path_factory.mktemp("campaign") / "bags"
    simulate(N_BAGS, bags, "ros2-mcap", 7, SimConfig(), 2)
    return bags


@pytest.fixture(scope="session")
def local_store(campaign: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The campaign ingested here (features and push events included), one bag at a time."""
    store = tmp_path_factory.mktemp("local") / "store"
    done = workbench("ingest", campaign, "--store", store)
    assert done.returncode == 0, done.stderr
    return store


@pytest.fixture
def dask_processes(tmp_path: Path) -> Iterator[DaskProcesses]:
    """A fresh scheduler and two workers for one test."""
    procs = start_dask(tmp_path / "dask")
    yield procs
    procs.stop()


@pytest.fixture(scope="module")
def shared_dask(tmp_path_factory: pytest.TempPathFactory) -> Iterator[DaskProcesses]:
    """A scheduler and two workers shared by the tests of a module (none may kill them)."""
    procs = start_dask(tmp_path_factory.mktemp("dask"))
    yield procs
    procs.stop()
