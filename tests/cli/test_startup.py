"""The start-up of ``workbench ingest --no-features`` stays lean (issue 18): the command imports
neither the perception stack, nor the simulator, nor libraries only other commands need.

Structural, not timed: a fresh interpreter runs the command on a one-frame MCAP bag and reports the
modules it imported (``bench/bench_startup.py`` measures the seconds)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from factories import make_clouds, make_wrenches, write_bag

NOT_IMPORTED = (
    "numba", "open3d", "sklearn", "scipy", "matplotlib", "mujoco", "duckdb", "pandas",
    "workbench.sim", "workbench.replay", "workbench.report", "workbench.analysis",
    # the feature stages: ingest --no-features only stores a viewing copy (features.pointcloud)
    "workbench.app.perception", "workbench.app.frames", "workbench.app.push", "workbench.features.frame",
    "workbench.features.config", "workbench.features._compiled",
    "pyarrow.compute",  # 0.1-0.3 s on import
    "yaml",  # rosbag2 metadata.yaml only
    "rosbags.typesys.stores.ros2_humble",  # the bag's own definitions suffice (300 classes otherwise)
    "typer", "click", "pydantic",  # the command line is argparse (cli.cmdline)
    "rich",  # only a progress display on a terminal
)

_RUN = """
import atexit, json, sys
atexit.register(lambda: print(json.dumps(sorted(sys.modules)), file=sys.stderr))
from workbench.cli import main
main(sys.argv[1:])
"""


def _modules_of(args: list[str]) -> set[str]:
    proc = subprocess.run([sys.executable, "-c", _RUN, *args], capture_output=True, text=True,
                          check=False, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return set(json.loads(proc.stderr.strip().splitlines()[-1]))


def test_ingest_without_features_imports_only_what_it_reads_and_stores(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "one.mcap", "mcap-ros2", make_clouds(1, 500), make_wrenches(50))
    modules = _modules_of(["ingest", str(bag), "--store", str(tmp_path / "store"), "--no-features"])
    assert "workbench.store" in modules  # the command ran through
    imported = sorted(m for m in modules if any(m == n or m.startswith(n + ".") for n in NOT_IMPORTED))
    assert imported == []


def test_help_imports_no_use_case_and_no_array_library() -> None:
    modules = _modules_of(["--help"])
    heavy = ("workbench.app.intake", "workbench.app.ingest", "workbench.store", "numpy", "pyarrow", "rosbags")
    assert [m for m in modules if m.startswith(heavy)] == []
