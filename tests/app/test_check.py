"""`workbench check [--repair]`: a damaged store is found, and what can be recomputed is restored."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from storesnap import differences, snapshot

from workbench.app.config import IngestConfig
from workbench.app.ingest import ingest
from workbench.app.perception import PerceptionConfig
from workbench.app.simulate import simulate
from workbench.features import PushConfig
from workbench.sim import SimConfig


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "workbench", *args], capture_output=True, text=True,
                          check=False, timeout=600)


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bags = tmp_path_factory.mktemp("bags")
    simulate(2, bags, "ros2-mcap", 3, SimConfig(), 1)
    return bags


def test_check_finds_a_deleted_and_a_truncated_table_and_repair_restores_both(
        tmp_path: Path, campaign: Path) -> None:
    root = tmp_path / "store"
    results = ingest([campaign], root, IngestConfig(), perception=PerceptionConfig(), push=PushConfig())
    assert [r.status for r in results] == ["ingested", "ingested"]
    before = snapshot(root)
    assert any(name == "obstacles" and t.num_rows for (name, _, _), t in before.items())
    assert any(name == "push_events" and t.num_rows for (name, _, _), t in before.items())
    clean = run("check", "--store", str(root))
    assert clean.returncode == 0, clean.stdout + clean.stderr
    assert "0 problem(s) found" in clean.stdout

    run_a, run_b = sorted({r.run_id for r in results if r.run_id})
    deleted = root / "runs" / run_a / "wrench.parquet"
    deleted.unlink()
    key = PerceptionConfig().key
    truncated = root / "features" / key / run_b / "obstacles.parquet"
    data = truncated.read_bytes()
    truncated.write_bytes(data[: len(data) // 2])

    found = run("check", "--store", str(root))
    assert found.returncode == 1
    assert str(deleted) in found.stderr
    assert str(truncated) in found.stderr
    assert "Traceback" not in found.stderr
    assert "workbench check --repair" in found.stdout

    fixed = run("check", "--repair", "--store", str(root))
    assert fixed.returncode == 0, fixed.stdout + fixed.stderr
    assert fixed.stdout.count("repaired") >= 2
    assert run("check", "--store", str(root)).returncode == 0
    assert differences(before, snapshot(root)) == []


def test_a_damaged_label_database_is_reported_and_not_touched(tmp_path: Path, campaign: Path) -> None:
    root = tmp_path / "store"
    ingest([campaign], root, IngestConfig())
    labels = root / "labels.sqlite"
    labels.write_bytes(b"this is not a database" * 100)
    res = run("check", "--repair", "--store", str(root))
    assert res.returncode == 1
    assert "label database" in res.stdout
    assert labels.read_bytes() == b"this is not a database" * 100


def test_check_of_a_folder_that_is_not_a_store_says_so(tmp_path: Path) -> None:
    res = run("check", "--store", str(tmp_path / "nothing"))
    assert res.returncode != 0
    assert len(res.stderr.strip().splitlines()) == 1
