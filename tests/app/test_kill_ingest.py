"""A SIGKILL at any moment of `ingest --jobs 2` loses nothing and leaves nothing running.

Twenty kills at seeded random moments of an ingest with features and push events; after each, a
plain re-ingest must give every table of a clean ingest (same units, same rows), and no process of
the killed command may be alive 10 s after the kill."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from storesnap import differences, snapshot

from workbench.app.simulate import simulate
from workbench.sim import SimConfig

pytestmark = pytest.mark.slow

N_KILLS = 20


def _ingest(bags: Path, store: Path, token: str) -> subprocess.Popen[bytes]:
    env = {**os.environ, "WORKBENCH_KILL_TEST": token}
    return subprocess.Popen([sys.executable, "-m", "workbench", "ingest", str(bags), "--store", str(store),
                             "--jobs", "2"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _processes_with(token: str) -> list[int]:
    """Live processes whose environment carries ``token`` (the command and every child it made)."""
    found = []
    needle = f"WORKBENCH_KILL_TEST={token}".encode()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if needle in (entry / "environ").read_bytes().split(b"\0"):
                stat = (entry / "stat").read_text()
                if stat.rsplit(")", 1)[1].split()[0] != "Z":  # zombies are dead, awaiting their reaper
                    found.append(int(entry.name))
        except OSError:
            continue
    return found


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bags = tmp_path_factory.mktemp("bags")
    simulate(2, bags, "ros2-mcap", 7, SimConfig(), 2)
    return bags


@pytest.mark.timeout(1800)  # twenty ingests and re-ingests: about 150 s on a quiet machine, 600 s+ at load 14
def test_twenty_kills_of_a_parallel_ingest_lose_nothing_and_leave_no_process(
        tmp_path: Path, campaign: Path) -> None:
    clean_store = tmp_path / "clean"
    t0 = time.monotonic()
    assert _ingest(campaign, clean_store, "clean").wait(timeout=600) == 0
    clean_s = time.monotonic() - t0
    clean = snapshot(clean_store)
    assert any(name == "push_events" for name, _, _ in clean)
    assert any(name == "obstacles" for name, _, _ in clean)

    rng = random.Random(13)
    survivors: list[str] = []
    for i in range(N_KILLS):
        store, token = tmp_path / f"killed{i}", f"kill{i}-{os.getpid()}"
        proc = _ingest(campaign, store, token)
        time.sleep(rng.uniform(0.25 * clean_s, clean_s))  # the first quarter is start-up
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        deadline = time.monotonic() + 10
        while _processes_with(token) and time.monotonic() < deadline:
            time.sleep(0.1)
        if _processes_with(token):
            survivors.append(f"kill {i}: {_processes_with(token)}")
            for pid in _processes_with(token):
                os.kill(pid, signal.SIGKILL)
        assert _ingest(campaign, store, f"again{i}").wait(timeout=600) == 0
        assert differences(clean, snapshot(store)) == [], f"kill {i}"
    assert survivors == []


def _delete_unit(root: Path, run_id: str, key: str) -> None:
    import shutil

    shutil.rmtree(root / "features" / key / run_id)


@pytest.mark.parametrize("cache", ["remembered", "forgotten"])
def test_a_run_whose_derived_tables_were_never_committed_is_completed_by_the_next_ingest(
        tmp_path: Path, campaign: Path, cache: str) -> None:
    """The state a kill between the run's commit and its features' (or push events') commit leaves:
    a plain re-ingest computes what is missing, whether or not the input cache knew the bag."""
    from workbench.app.config import IngestConfig
    from workbench.app.ingest import ingest
    from workbench.app.perception import PerceptionConfig
    from workbench.core import config_hash
    from workbench.features import PushConfig

    root = tmp_path / "store"
    first = ingest([campaign], root, IngestConfig(), perception=PerceptionConfig(), push=PushConfig())
    clean = snapshot(root)
    a, b = sorted(r.run_id for r in first if r.run_id)[:2]
    _delete_unit(root, a, PerceptionConfig().key)
    _delete_unit(root, b, config_hash(PushConfig()))
    if cache == "forgotten":
        (root / "inputs.sqlite").unlink()
    again = ingest([campaign], root, IngestConfig(), perception=PerceptionConfig(), push=PushConfig())
    assert {r.status for r in again} == {"exists"}
    notes = {r.run_id: r.message for r in again}
    assert "features computed" in notes[a]
    assert "push events computed" in notes[b]
    assert differences(clean, snapshot(root)) == []
