"""The one loop that runs a use case over many items (bags, runs): here, in a process pool, or on a
Dask cluster (:mod:`workbench.app.cluster`, only when a cluster is named).

Ingest, ``workbench features``, push detection and replay all go through :func:`run_each`: results
come back in item order, ``on_result`` hears each as it is ready, and a failure of one item is that
item's result (``on_fault``) while the others go on. Pool workers die with the process that started
them (:func:`die_with_parent`), so a killed command leaves no orphans behind.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Literal, TypeVar

from workbench.app.faults import RUN_FAULTS
from workbench.core.progress import task

__all__ = ["die_with_parent", "run_each", "worker_faults"]

T = TypeVar("T")
R = TypeVar("R")


def worker_faults() -> tuple[type[Exception], ...]:
    """What one item's work may raise and still be only that item's failure: :data:`RUN_FAULTS`, and
    ``BrokenProcessPool`` (a worker that died breaks the pool: the items it had are failed, not the
    command) once a process pool has been imported. Only a pool raises it, and importing one
    (multiprocessing) costs some 8 ms of a command that runs in one process."""
    pool = sys.modules.get("concurrent.futures.process")
    return RUN_FAULTS if pool is None else (*RUN_FAULTS, pool.BrokenProcessPool)

StartMethod = Literal["fork", "spawn", "forkserver"]


def run_each(items: Sequence[T], work: Callable[[T], R], *, jobs: int = 1,
             on_result: Callable[[R], None] | None = None,
             on_fault: Callable[[T, BaseException], R] | None = None,
             in_process: Callable[[T], R] | None = None,
             start_method: StartMethod | None = None,
             progress: str | None = None,
             describe: Callable[[R], str] | None = None,
             cluster: str | None = None, shared: Path | None = None) -> list[R]:
    """``work(item)`` for every item, in ``jobs`` worker processes when ``jobs > 1`` and there is
    more than one item, else here (``in_process`` replaces ``work`` then, e.g. to use threads that
    a pool worker must not start).

    Results are in item order; ``on_result`` sees each as it is ready (in order). With ``on_fault``
    an error of :func:`worker_faults` becomes ``on_fault(item, err)``; without, it propagates.
    ``work`` must be picklable for a pool (a module-level function or a ``functools.partial`` of
    one); ``start_method`` picks the pool's (``spawn`` for libraries that do not survive a fork).
    ``progress`` names the work for the progress listener (:mod:`workbench.core.progress`), which
    hears ``describe(result)`` (default ``str(item)``) as each item is settled.

    With ``cluster`` (an address: ``tcp://HOST:PORT`` or ``local:N``) every item is a task of that
    Dask cluster instead (:func:`workbench.app.cluster.run_on_cluster`; ``jobs``, ``in_process`` and
    ``start_method`` do not apply), whose workers must all see ``shared`` (the folder the tasks
    write to) at the same path; results, ``on_result``, ``on_fault`` and progress are as here.
    """
    if progress is None:
        return _run_each(items, work, jobs, on_result, on_fault, in_process, start_method, None, describe,
                         cluster, shared, "task")
    with task(progress, len(items)) as advance:
        return _run_each(items, work, jobs, on_result, on_fault, in_process, start_method, advance, describe,
                         cluster, shared, progress)


def _run_each(items: Sequence[T], work: Callable[[T], R], jobs: int,
              on_result: Callable[[R], None] | None,
              on_fault: Callable[[T, BaseException], R] | None,
              in_process: Callable[[T], R] | None,
              start_method: StartMethod | None,
              advance: Callable[[str], None] | None,
              describe: Callable[[R], str] | None,
              cluster: str | None, shared: Path | None, label: str) -> list[R]:
    results: list[R] = []

    def settle(item: T, get: Callable[[], R]) -> None:
        if on_fault is None:
            res = get()
        else:
            try:
                res = get()
            except worker_faults() as err:
                res = on_fault(item, err)
        results.append(res)
        if on_result is not None:
            on_result(res)
        if advance is not None:
            advance(describe(res) if describe is not None else str(item))

    if cluster is not None and items:
        from workbench.app.cluster import run_on_cluster

        run_on_cluster(cluster, shared, items, work, settle, label)
        return results
    if jobs <= 1 or len(items) <= 1:
        here = in_process or work
        for item in items:
            settle(item, lambda item=item: here(item))  # type: ignore[misc]
        return results
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    context = multiprocessing.get_context(start_method) if start_method else None
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=die_with_parent,
                             initargs=(os.getpid(),)) as pool:
        futures = [pool.submit(work, item) for item in items]
        for item, fut in zip(items, futures, strict=True):
            settle(item, fut.result)
    return results


# -- worker processes ---------------------------------------------------------------------------

_PR_SET_PDEATHSIG = 1
_WATCH_S = 0.5
"""How often a worker checks that the command that started it is still alive."""


def die_with_parent(main_pid: int) -> None:
    """Make a pool worker die with the process that started it, whatever the start method.

    A SIGKILLed parent runs no cleanup, and pool workers would live on, reparented to init: on
    Linux the kernel sends SIGKILL to the worker when its parent dies (``PR_SET_PDEATHSIG``); a
    watchdog thread covers the rest (other systems, and the forkserver method, whose workers are
    children of the fork server rather than of the command). A worker whose parent is already gone
    when it starts exits at once. Killing a worker mid-run is safe: runs are committed atomically.
    """
    parent = os.getppid()
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no prctl: the watchdog alone
            pass
    if not _alive(main_pid, parent):  # the parent died before the death signal was armed
        os._exit(1)
    watchdog = threading.Thread(target=_watch, args=(main_pid, parent), name="worker-watchdog",
                                daemon=True)
    watchdog.start()


def _watch(main_pid: int, parent: int) -> None:
    while _alive(main_pid, parent):
        time.sleep(_WATCH_S)
    os._exit(1)


def _alive(main_pid: int, parent: int) -> bool:
    """Whether this worker's parent and the command's process (``main_pid``) are both still there."""
    if os.getppid() != parent:
        return False
    if main_pid == parent:
        return True
    try:
        os.kill(main_pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - the pid exists (reused by another user)
        return True
    return True
