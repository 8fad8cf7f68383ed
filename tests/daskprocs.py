"""Real Dask schedulers and workers as subprocesses on loopback, and the workbench command in a
subprocess, for the cluster tests (tests/cluster)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

BIN = Path(sys.executable).parent


def workbench(*args: str | Path, cwd: Path | None = None, timeout: float = 240
              ) -> subprocess.CompletedProcess[str]:
    """``workbench ARGS`` in a subprocess, its output captured."""
    return subprocess.run([str(BIN / "workbench"), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd, check=False)


@dataclass
class DaskProcesses:
    """A scheduler and its workers, each a subprocess of the test."""

    address: str
    scheduler: subprocess.Popen[bytes]
    workers: list[subprocess.Popen[bytes]] = field(default_factory=list)
    """Each runs its tasks in its own process (no nanny; a wrapper ``exec``s it): its PID is the worker's."""

    def stop(self) -> None:
        for proc in [*self.workers, self.scheduler]:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in [*self.workers, self.scheduler]:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)


def start_dask(where: Path, n_workers: int = 2, wrap: Sequence[str] = ()) -> DaskProcesses:
    """``dask scheduler`` on a random free loopback port and ``n_workers`` ``dask worker`` processes
    (one thread each, no nanny, so that a worker's PID is the process running its tasks); ``wrap``
    is a command line the workers are started under (e.g. ``unshare``). The workers run in their
    own folder, so that the tasks cannot lean on the client's working directory."""
    where.mkdir(parents=True, exist_ok=True)
    info = where / "scheduler.json"
    log = (where / "scheduler.log").open("wb")
    scheduler = subprocess.Popen([str(BIN / "python"), "-m", "distributed.cli.dask_scheduler", "--host",
                                  "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file",
                                  str(info)], stdout=log, stderr=log, cwd=where)
    procs = DaskProcesses("", scheduler)
    try:
        deadline = time.monotonic() + 60
        while not info.is_file() and time.monotonic() < deadline:
            assert scheduler.poll() is None, (where / "scheduler.log").read_text()
            time.sleep(0.1)
        procs.address = json.loads(info.read_text())["address"]
        assert procs.address.startswith("tcp://127.0.0.1:")
        for i in range(n_workers):
            home = where / f"worker{i}"
            home.mkdir()
            cmd = [str(BIN / "dask"), "worker", procs.address, "--nthreads", "1", "--no-nanny",
                   "--no-dashboard", "--name", f"w{i}"]
            wlog = (home / "worker.log").open("wb")
            procs.workers.append(subprocess.Popen([*wrap, *cmd], stdout=wlog, stderr=wlog, cwd=home))
        _wait_for_workers(procs, n_workers, deadline)
    except BaseException:
        procs.stop()
        raise
    return procs


def _wait_for_workers(procs: DaskProcesses, n: int, deadline: float) -> None:
    from distributed import Client

    with Client(procs.address, timeout=30) as client:
        client.wait_for_workers(n, timeout=max(1.0, deadline - time.monotonic()))
