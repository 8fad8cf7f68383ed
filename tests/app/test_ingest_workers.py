"""Ingest worker processes die with the ingest that started them, whatever the start method.

Every process of a test carries a unique environment variable, so whatever it started can be found
in /proc after the main process is SIGKILLed (the workers are then children of init).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest
from factories import make_clouds, make_wrenches, write_bag

pytestmark = pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="needs Linux /proc")

MARKER = "WORKBENCH_TEST_PROCESS_GROUP"
GRACE_S = 10.0


def _state(pid: int) -> str | None:
    """The /proc state letter of ``pid`` (``None`` when it is gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()[0]


def _alive(pid: int) -> bool:
    return _state(pid) not in (None, "Z", "X")  # a zombie has exited (init may be slow to reap it)


def _marked(tag: str) -> list[int]:
    """Live processes whose environment holds ``MARKER=tag``."""
    needle = f"{MARKER}={tag}".encode()
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            env = (entry / "environ").read_bytes()
        except OSError:
            continue
        if needle in env.split(b"\0") and _alive(int(entry.name)):
            found.append(int(entry.name))
    return found


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid and _alive(int(entry.name)):
                out.append(int(entry.name))
    return out


def _writing(store: Path) -> bool:
    staging = store / "staging"
    return staging.is_dir() and any(p.is_file() and p.stat().st_size > 0 for p in staging.rglob("*.parquet"))


def _wait_until_gone(tag: str) -> list[int]:
    deadline = time.monotonic() + GRACE_S
    left = _marked(tag)
    while left and time.monotonic() < deadline:
        time.sleep(0.1)
        left = _marked(tag)
    return left


def _kill_leftovers(pids: list[int]) -> None:
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


def test_a_killed_jobs_2_ingest_leaves_no_process_behind(tmp_path: Path) -> None:
    bags = tmp_path / "bags"
    bags.mkdir()
    for i in range(4):
        write_bag(bags / f"run{i}.bag", "ros1", make_clouds(12, 20_000, seed=i), make_wrenches(500, seed=i))
    tag = uuid.uuid4().hex
    env = dict(os.environ, **{MARKER: tag})
    store = tmp_path / "store"
    proc = subprocess.Popen([sys.executable, "-m", "workbench", "ingest", str(bags), "--jobs", "2",
                             "--store", str(store)],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    left: list[int] = []
    try:
        deadline = time.monotonic() + 120
        workers: list[int] = []
        while time.monotonic() < deadline and proc.poll() is None:
            workers = _children(proc.pid)
            if len(workers) >= 2 and _writing(store):  # mid-run: a worker is writing a run
                break
            time.sleep(0.02)
        assert proc.poll() is None, "ingest finished before it could be killed: make the bags bigger"
        assert len(workers) >= 2, workers
        proc.send_signal(signal.SIGKILL)
        proc.wait()

        left = _wait_until_gone(tag)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    _kill_leftovers(left)
    assert left == [], f"processes alive {GRACE_S:.0f} s after the kill: {left} (workers were {workers})"


_POOL_SCRIPT = """
import multiprocessing, os, sys, time
from concurrent.futures import ProcessPoolExecutor
from workbench.app.runloop import die_with_parent

if __name__ == "__main__":
    ctx = multiprocessing.get_context(sys.argv[1])
    pool = ProcessPoolExecutor(2, mp_context=ctx, initializer=die_with_parent, initargs=(os.getpid(),))
    pids = set()
    while len(pids) < 2:  # a worker that ran a task has run its initializer
        pids.update(f.result() for f in [pool.submit(os.getpid) for _ in range(8)])
        time.sleep(0.05)
    futures = [pool.submit(time.sleep, 120) for _ in range(2)]
    time.sleep(0.5)
    print(" ".join(str(pid) for pid in pids), flush=True)
    time.sleep(120)
"""


@pytest.mark.parametrize("method", ["fork", "spawn", "forkserver"])
def test_pool_workers_die_with_their_parent_for_every_start_method(tmp_path: Path, method: str) -> None:
    tag = uuid.uuid4().hex
    script = tmp_path / "pool.py"
    script.write_text(_POOL_SCRIPT)
    proc = subprocess.Popen([sys.executable, str(script), method], env=dict(os.environ, **{MARKER: tag}),
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        workers = [int(p) for p in proc.stdout.readline().split()]
        assert len(workers) == 2
        assert all(_alive(w) for w in workers)
        proc.send_signal(signal.SIGKILL)
        proc.wait()

        left = _wait_until_gone(tag)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    _kill_leftovers(left)
    assert left == [], f"{method}: processes alive {GRACE_S:.0f} s after the kill: {left}"


def test_a_pool_worker_killed_mid_ingest_fails_its_bags_and_the_command_finishes(tmp_path: Path) -> None:
    """A worker killed (the kernel's OOM killer, a user's kill) breaks the process pool: the bags it
    had, and those not started, are FAILED lines naming why; the bags already stored stay; the command
    ends with its summary (exit 1, not a traceback); the next ingest stores the rest."""
    bags = tmp_path / "bags"
    bags.mkdir()
    for i in range(4):
        write_bag(bags / f"run{i}.bag", "ros1", make_clouds(12, 20_000, seed=i), make_wrenches(500, seed=i))
    store = tmp_path / "store"
    proc = subprocess.Popen([sys.executable, "-m", "workbench", "ingest", str(bags), "--jobs", "2",
                             "--store", str(store), "--no-features"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        workers: list[int] = []
        while time.monotonic() < deadline and proc.poll() is None:
            workers = _children(proc.pid)
            if len(workers) >= 2 and _writing(store):
                break
            time.sleep(0.02)
        assert proc.poll() is None, "ingest finished before a worker could be killed: make the bags bigger"
        os.kill(workers[0], signal.SIGKILL)
        out, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert "Traceback" not in err, err
    failed = [line for line in out.splitlines() if line.startswith("FAILED")]
    assert failed, out
    assert all(f"{bags}/run" in line and "worker process reading it died" in line for line in failed), failed
    assert proc.returncode == 1, (out, err)
    assert out.splitlines()[-1].endswith(f"input(s) stored in {store}")
    again = subprocess.run([sys.executable, "-m", "workbench", "ingest", str(bags), "--store", str(store),
                            "--no-features"], capture_output=True, text=True, check=False, timeout=300)
    assert again.returncode == 0, again.stderr
    assert f"4 of 4 input(s) stored in {store}" in again.stdout, again.stdout
    # what the first ingest stored is there ("exists"); a FAILED bag is stored now, or was by the killed
    # worker just before it died (then "exists" too: nothing is half stored either way)
    stored_now = {line.split()[1] for line in again.stdout.splitlines() if line.startswith("ok ")}
    assert stored_now <= {line.split()[1].removesuffix(":") for line in failed}, (failed, again.stdout)
