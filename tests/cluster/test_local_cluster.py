"""`--cluster local:2` (a LocalCluster of two worker processes started for the command) gives what the
same command gives here: features, push events, a simulated campaign and replays.

Compared with :mod:`storesnap` (which leaves out ``runs.ingested_at_ns``); replays also leave out
``replays.seconds``, the wall time of each replay."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from daskprocs import workbench
from storesnap import differences, snapshot

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def decoded(campaign: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The campaign ingested without features or push events."""
    store = tmp_path_factory.mktemp("decoded") / "store"
    done = workbench("ingest", campaign, "--store", store, "--no-features")
    assert done.returncode == 0, done.stderr
    return store


def _both(store: Path, tmp_path: Path, *args: str) -> tuple[Path, Path]:
    """``workbench ARGS --store`` on two copies of ``store``: here, and with ``--cluster local:2``."""
    here, there = tmp_path / "here", tmp_path / "there"
    shutil.copytree(store, here)
    shutil.copytree(store, there)
    a = workbench(*args, "--store", here)
    b = workbench(*args, "--store", there, "--cluster", "local:2")
    assert a.returncode == b.returncode == 0, (a.stderr, b.stderr)
    return here, there


def test_features_on_a_local_cluster_are_the_local_ones(decoded: Path, campaign: Path,
                                                        tmp_path: Path) -> None:
    two = ",".join(sorted(p.name for p in campaign.iterdir() if p.name.startswith("sim_") and p.is_dir())[:2])
    here, there = _both(decoded, tmp_path, "features", "--runs", two)
    a, b = snapshot(here), snapshot(there)
    assert any(name == "obstacles" for name, _, _ in b)
    assert differences(a, b) == []


def test_push_events_on_a_local_cluster_are_the_local_ones(decoded: Path, tmp_path: Path) -> None:
    here, there = _both(decoded, tmp_path, "push-events")
    a, b = snapshot(here), snapshot(there)
    assert any(name == "push_events" for name, _, _ in b)
    assert differences(a, b) == []


def test_a_campaign_simulated_on_a_local_cluster_has_the_same_bytes(campaign: Path, tmp_path: Path) -> None:
    done = workbench("simulate", "--out", tmp_path / "bags", "--runs", "2", "--seed", "7", "--cluster",
                     "local:2", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    made = sorted(p.name for p in (tmp_path / "bags").iterdir())
    assert len([m for m in made if m.startswith("sim_") and not m.endswith(".json")]) == 2
    assert not [m for m in made if m.startswith(".")]  # no temporary folder left
    for name in made:
        if name == "campaign.json":
            continue
        mine, theirs = tmp_path / "bags" / name, campaign / name  # the campaign's first two runs, seed 7
        files = sorted(p.relative_to(mine) for p in mine.rglob("*")) if mine.is_dir() else [Path()]
        for rel in files:
            if (mine / rel).is_file():
                assert (mine / rel).read_bytes() == (theirs / rel).read_bytes(), name


def test_replays_on_a_local_cluster_are_the_local_ones(local_store: Path, campaign: Path,
                                                       tmp_path: Path) -> None:
    runs = sorted(p.name for p in campaign.iterdir() if p.name.startswith("sim_") and p.is_dir())[:2]
    here, there = _both(local_store, tmp_path, "replay", *runs, "--truth")
    a, b = snapshot(here), snapshot(there)
    replays = [k for k in b if k[0] == "replays"]
    assert len(replays) == len(runs)
    for key in replays:
        a[key], b[key] = a[key].drop_columns(["seconds"]), b[key].drop_columns(["seconds"])
    assert differences(a, b) == []



_DYING = """
import os
from workbench.app.runloop import run_each
from workbench.core import ClusterError


class Work:
    def __call__(self, item):
        if item == 1:
            os._exit(1)  # the worker dies, as in an out-of-memory kill
        return item


def fault(item, err):
    assert isinstance(err, ClusterError), err
    print("fault", item, err)
    return -1


if __name__ == "__main__":
    print("results", run_each([0, 1, 2], Work(), cluster="local:2", on_fault=fault))
"""


def test_a_task_whose_workers_keep_dying_is_that_items_failure_and_the_others_finish(tmp_path: Path) -> None:
    """The scheduler gives a task whose worker died to a fresh worker until its allowed failures are
    spent; then it is that item's ``on_fault`` (ingest: a FAILED line for that bag), and the other
    items are done. (A script of its own: the work is a class of ``__main__``, sent by value.)"""
    import subprocess
    import sys

    script = tmp_path / "dying.py"
    script.write_text(_DYING)
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, check=False,
                          timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "results [0, -1, 2]" in done.stdout
    [fault] = [line for line in done.stdout.splitlines() if line.startswith("fault")]
    assert fault.startswith("fault 1 1: the Dask workers running it died")
