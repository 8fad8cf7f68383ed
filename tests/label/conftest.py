"""Fixtures for the label tests: small stores of real ingested bags, and the CLI run in-process
(``feature_rows.py`` beside this file is put on the import path)."""

from __future__ import annotations

import shutil
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from factories import make_clouds, make_wrenches, write_bag

from workbench.app.config import IngestConfig
from workbench.app.ingest import ingest

sys.path.insert(0, str(Path(__file__).resolve().parent))

REPO = Path(__file__).resolve().parents[2]
SCREENSHOTS = REPO / "test-output" / "label"

# bag names like the study's: terrain, rock and run number
BAG_NAMES = ("flat_rock1_run001.bag", "uphill_rock2_run002.bag", "downhill_rock3_run003.bag",
             "flat_rock4_run004.bag")


def _make_store(root: Path, bags: Path) -> Path:
    results = ingest([bags], root, IngestConfig())
    assert all(r.status == "ingested" for r in results), results
    return root


@pytest.fixture(scope="session")
def template_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A store with the four BAG_NAMES runs (tiny factory bags), built once per session."""
    base = tmp_path_factory.mktemp("label-template")
    bags = base / "bags"
    bags.mkdir()
    for i, name in enumerate(BAG_NAMES):
        write_bag(bags / name, "ros1", make_clouds(2, 200, seed=10 + i), make_wrenches(400, seed=10 + i))
    return _make_store(base / "store", bags)


@pytest.fixture
def store_root(template_store: Path, tmp_path: Path) -> Path:
    """A fresh copy of the template store (no labels yet) for one test."""
    return Path(shutil.copytree(template_store, tmp_path / "store"))


@pytest.fixture(scope="session")
def sim_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A store of four simulated pushing runs (sim_<terrain>_<rock>_run<NNN>), built once per session."""
    from workbench.app.simulate import simulate
    from workbench.sim import SimConfig

    base = tmp_path_factory.mktemp("label-sim")
    simulate(4, base / "bags", "ros2-mcap", 3, SimConfig(), 1)
    return _make_store(base / "store", base / "bags")


@pytest.fixture
def sim_store(sim_template: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(sim_template, tmp_path / "sim-store"))


@dataclass
class CliResult:
    code: int
    out: str
    err: str


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str]) -> Callable[..., CliResult]:
    """Run ``workbench <args>`` in this process through the CLI's real error boundary."""
    from workbench.cli.cmd_label import label_app
    from workbench.cli.main import app, main

    if "label" not in app.commands:
        app.add_group(label_app, name="label")

    def run(*args: str) -> CliResult:
        capsys.readouterr()
        with pytest.raises(SystemExit) as exc:
            main([str(a) for a in args])
        out = capsys.readouterr()
        code = exc.value.code
        return CliResult(code if isinstance(code, int) else 1, out.out, out.err)

    return run


@pytest.fixture
def screenshots() -> Path:
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    return SCREENSHOTS
