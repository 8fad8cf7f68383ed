"""`workbench ingest --cluster tcp://...` on a real scheduler and two workers (subprocesses on
loopback) stores exactly what a local ingest stores: every table, row for row, also when a worker is
killed mid-run; a bad bag is that bag's failure as on one machine; a store the workers cannot see
is refused.

Compared with :mod:`storesnap`, which leaves out ``runs.ingested_at_ns`` only (the wall-clock time
of the ingest); no table records a host name. Paths are given absolute to both ingests, so that
``runs.source_path`` is the same."""

from __future__ import annotations

import re
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
from daskprocs import BIN, DaskProcesses, start_dask, workbench
from heard import Heard
from storesnap import differences, snapshot

from workbench.store import Store

pytestmark = pytest.mark.slow


def _lines(out: str) -> list[str]:
    """The per-input lines without their timings (which differ from run to run)."""
    return [re.sub(r" \(\d+\.\d s\)$", "", line) for line in out.splitlines()]


def test_an_ingest_on_a_cluster_stores_what_a_local_ingest_stores(
        campaign: Path, local_store: Path, shared_dask: DaskProcesses, tmp_path: Path) -> None:
    store = tmp_path / "store"
    done = workbench("ingest", campaign, "--store", store, "--cluster", shared_dask.address, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    n_runs = len(Store.open(local_store).run_ids())
    assert sum(line.startswith("ok ") for line in done.stdout.splitlines()) == n_runs
    local, cluster = snapshot(local_store), snapshot(store)
    assert {name for name, _, _ in local} >= {"runs", "frames", "wrench", "clouds", "obstacles",
                                              "push_events"}
    assert differences(local, cluster) == []


def _bag_open_by(pid: int, campaign: Path) -> bool:
    """Whether process ``pid`` has a file of the campaign open (it is reading a bag: mid-task)."""
    try:
        fds = list(Path(f"/proc/{pid}/fd").iterdir())
    except OSError:
        return False
    for fd in fds:
        try:
            if Path(fd.readlink()).is_relative_to(campaign):
                return True
        except OSError:
            continue
    return False


def test_a_worker_killed_mid_run_loses_nothing_and_duplicates_nothing(
        campaign: Path, local_store: Path, dask_processes: DaskProcesses, tmp_path: Path) -> None:
    store = tmp_path / "store"
    n_runs = len(Store.open(local_store).run_ids())
    proc = subprocess.Popen([str(BIN / "workbench"), "ingest", str(campaign), "--store", str(store),
                             "--cluster", dask_processes.address], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        killed = None
        deadline = time.monotonic() + 180
        while killed is None and proc.poll() is None and time.monotonic() < deadline:
            committed = len(list((store / "runs").glob("*"))) if (store / "runs").is_dir() else 0
            if committed >= 1:  # the first run has landed: kill a worker that is reading a bag now
                for worker in dask_processes.workers:
                    if _bag_open_by(worker.pid, campaign):
                        worker.send_signal(signal.SIGKILL)
                        killed = (worker.pid, committed, proc.poll())
                        break
            time.sleep(0.01)
        out, err = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert killed is not None, "no worker was caught mid-task"
    pid, committed_at_kill, ingest_status_at_kill = killed
    assert ingest_status_at_kill is None  # the kill was before the end
    assert committed_at_kill < n_runs
    assert [w.wait(timeout=10) for w in dask_processes.workers if w.pid == pid] == [-signal.SIGKILL]
    assert proc.returncode == 0, err
    # Every bag stored once: "ok", or "exists" when the killed worker had committed the run before it
    # died and the retried task found it (completing any derived rows it had not written).
    stored = [line for line in out.splitlines() if line.startswith(("ok ", "exists "))]
    assert len(stored) == n_runs, out
    assert f"{n_runs} of {n_runs} input(s) stored" in out
    runs = Store.open(store).table("runs")
    assert runs.num_rows == n_runs == len(set(runs.column("run_id").to_pylist()))
    assert differences(snapshot(local_store), snapshot(store)) == []


def test_a_bad_bag_is_that_bags_failure_on_a_cluster_as_here(
        campaign: Path, shared_dask: DaskProcesses, tmp_path: Path) -> None:
    bags = tmp_path / "bags"
    bags.mkdir()
    good = sorted(campaign.iterdir())[0]
    shutil.copytree(good, bags / good.name) if good.is_dir() else shutil.copy(good, bags)
    (bags / "broken.mcap").write_bytes(b"not a bag at all " * 64)
    here = workbench("ingest", bags, "--store", tmp_path / "here", "--no-features")
    there = workbench("ingest", bags, "--store", tmp_path / "there", "--no-features", "--cluster",
                      shared_dask.address)
    assert here.returncode == there.returncode == 1  # an input could not be ingested
    assert _lines(here.stdout.replace(str(tmp_path / "here"), "STORE")) == _lines(
        there.stdout.replace(str(tmp_path / "there"), "STORE"))
    assert any(line.startswith("FAILED") and "broken.mcap" in line for line in there.stdout.splitlines())
    assert here.stderr == there.stderr
    assert differences(snapshot(tmp_path / "here"), snapshot(tmp_path / "there")) == []


def test_a_store_the_workers_cannot_see_is_refused_in_one_line(campaign: Path, tmp_path: Path) -> None:
    hidden = tmp_path / "hidden"
    hidden.mkdir()
    if subprocess.run(["unshare", "-m", "true"], capture_output=True, check=False).returncode != 0:
        pytest.skip("needs unshare -m (a private mount namespace) to hide a folder from the workers")
    # The worker sees an empty tmpfs where the client sees the store's folder.
    hide = f'mount -t tmpfs none "{hidden}" && exec "$@"'
    procs = start_dask(tmp_path / "dask", n_workers=1, wrap=["unshare", "-m", "sh", "-c", hide, "sh"])
    try:
        done = workbench("ingest", campaign, "--store", hidden / "store", "--no-features", "--cluster",
                         procs.address)
    finally:
        procs.stop()
    assert done.returncode == 1
    [line] = done.stderr.splitlines()
    assert line.startswith(f"workbench: error: {hidden / 'store'}: not visible to Dask worker tcp://127.0.0.1:")
    assert "same path" in line
    assert "Traceback" not in done.stderr
    assert not list((hidden / "store" / "runs").glob("*"))  # nothing was submitted


def test_large_bags_are_read_by_parts_and_perceived_by_frame_batches_on_the_workers(
        campaign: Path, local_store: Path, shared_dask: DaskProcesses, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The client only cuts, merges and commits: a frame perceived here would raise. The tables are
    those of the local ingest, which read each bag whole and perceived its frames while reading."""
    from workbench.app import perception
    from workbench.app.config import IngestConfig
    from workbench.app.ingest import ingest
    from workbench.app.intake import load_ingest_setup
    from workbench.core.progress import listening

    def here(*args: object, **kwargs: object) -> None:
        raise AssertionError("the client perceived a frame")

    monkeypatch.setattr(perception, "perceive", here)
    setup = load_ingest_setup(None)
    heard = Heard()
    with listening(heard):
        results = ingest([campaign.absolute()], tmp_path / "store",
                         IngestConfig(split_bytes=3 << 20, frames_per_task=5), perception=setup.perception,
                         push=setup.push, cluster=shared_dask.address)
    assert [r.status for r in results] == ["ingested"] * len(results)
    assert len(results) == len(Store.open(local_store).run_ids())
    assert sum(" part " in i for i in heard.items) >= 2 * len(results)
    assert sum(" frames " in i for i in heard.items) >= 4 * len(results)
    assert differences(snapshot(local_store), snapshot(tmp_path / "store")) == []
