"""The Dask backend of :func:`workbench.app.runloop.run_each`: the same items, on a cluster.

``--cluster ADDRESS`` (or ``[cluster] address`` in the config file) names where the work runs:
``tcp://host:8786`` connects to a running ``dask scheduler``; ``local:N`` starts a
``LocalCluster`` of N single-threaded worker processes for the command's duration. Without it
nothing here runs and Dask is never imported (this module imports it inside its functions only).

Each item is one task (``client.submit`` with a key made from the work and the item, so the same
item of the same command has the same key); the task writes its results into the shared store
itself, with the store's atomic commit, and returns its result object to the client, which settles
results in item order as the local pool does (progress, ``on_result`` and ``on_fault`` behave the
same). A task's bad-input error (:data:`~workbench.app.faults.RUN_FAULTS`) is caught on the worker
and returned, so it is that item's failure and never retried; a worker that dies mid-task has its
tasks rescheduled by the scheduler (up to its ``allowed-failures``), and a task whose workers kept
dying is that item's failure (:class:`~workbench.core.ClusterError`). Re-running an item is safe:
a run is committed in one rename under its lock, and a second commit of the same content finds
it stored. Before anything is submitted every worker must see the shared folder (the store, or a
simulated campaign's folder) at the same path: the client writes a probe file with a random token
there and each worker reads it back (:func:`check_shared`).
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import pickle
import re
import secrets
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Generic, TypeVar

from workbench.app.faults import RUN_FAULTS
from workbench.core import ClusterError, ConfigError, load_config

if TYPE_CHECKING:
    from distributed import Client

__all__ = ["ClusterConfig", "check_shared", "cluster_address", "load_cluster_config", "open_client",
           "run_on_cluster", "session"]

T = TypeVar("T")
R = TypeVar("R")

_LOCAL = re.compile(r"local:([1-9][0-9]{0,3})")
_REMOTE = re.compile(r"(tcp|tls|ucx|inproc)://[^\s/]+")

CONNECT_TIMEOUT_S = 20
"""How long the client waits for the scheduler, and for its first worker."""

RETRIES = 2
"""Extra attempts of a task that raised something other than a bad-input error (an ``OSError`` of
a shared filesystem, say). A worker's death is not counted here: the scheduler reschedules the
tasks of a dead worker up to ``distributed.scheduler.allowed-failures`` times (default 3)."""

PROBE_PREFIX = ".workbench-cluster-probe-"
"""Name of the probe file the client writes into the shared folder (removed after the check)."""


def _check_address(address: str) -> None:
    if not (_LOCAL.fullmatch(address) or _REMOTE.fullmatch(address)):
        raise ConfigError(f"cluster address {address!r} is neither tcp://HOST:PORT (a running Dask "
                          "scheduler) nor local:N (N worker processes on this machine)")


@dataclass(frozen=True)
class ClusterConfig:
    """The ``[cluster]`` table: where ``--cluster`` commands run their work (``--cluster`` wins).

    ``address``: ``tcp://HOST:PORT`` of a running Dask scheduler, or ``local:N`` for a local cluster
    of N worker processes started for the command; unset runs on this machine as before."""

    address: str | None = None

    def __post_init__(self) -> None:
        if self.address is not None:
            _check_address(self.address)


def load_cluster_config(path: Path | None) -> ClusterConfig:
    """The ``[cluster]`` table of the TOML file at ``path`` (defaults when None)."""
    return load_config(ClusterConfig, path, section="cluster")


def cluster_address(flag: str | None, config: Path | None) -> str | None:
    """The cluster a command runs on: ``--cluster`` (``flag``) when given, else ``[cluster] address``
    of the config file ``config``, else None (this machine). A malformed address is a ConfigError."""
    if flag is not None:
        _check_address(flag)
        return flag
    return load_cluster_config(config).address if config is not None else None


# -- the client ---------------------------------------------------------------------------------

@dataclass
class _Session:
    client: Client
    checked: set[str]


_SESSIONS: dict[str, _Session] = {}
"""The clients kept open by :func:`session`, by address."""


@contextlib.contextmanager
def session(address: str) -> Iterator[None]:
    """Keep one client of ``address`` for the block: every :func:`run_on_cluster` inside it uses that
    client (and its workers, warm between the stages of one command: a ``local:N`` cluster is started
    once) and checks each shared folder once. Nested sessions of one address share the outer one."""
    if address in _SESSIONS:
        yield
        return
    with open_client(address) as client:
        _SESSIONS[address] = _Session(client, set())
        try:
            yield
        finally:
            del _SESSIONS[address]


@contextlib.contextmanager
def open_client(address: str) -> Iterator[Client]:
    """A Dask client of ``address`` for the block: connected to the scheduler at ``tcp://...``
    (waiting for a first worker), or of a ``LocalCluster`` started for ``local:N`` and closed after.
    Inside a :func:`session` of ``address`` it is the session's client (left open)."""
    _check_address(address)
    kept = _SESSIONS.get(address)
    if kept is not None:
        yield kept.client
        return
    from distributed import Client, LocalCluster

    local = _LOCAL.fullmatch(address)
    with contextlib.ExitStack() as stack:
        if local is not None:
            cluster = stack.enter_context(LocalCluster(  # type: ignore[no-untyped-call]
                n_workers=int(local.group(1)), threads_per_worker=1, processes=True, dashboard_address=None,
                silence_logs=logging.ERROR, scheduler_kwargs=_QUIET_SCHEDULER))
            client = stack.enter_context(Client(cluster))  # type: ignore[no-untyped-call]
        else:
            try:
                client = stack.enter_context(
                    Client(address, timeout=CONNECT_TIMEOUT_S))  # type: ignore[no-untyped-call]
            except (OSError, TimeoutError) as err:
                raise ClusterError(f"cannot reach the Dask scheduler at {address} ({_reason(err)}); start "
                                   "one with 'dask scheduler' or check --cluster") from err
            try:
                client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
            except TimeoutError as err:
                raise ClusterError(f"the Dask scheduler at {address} has no workers after "
                                   f"{CONNECT_TIMEOUT_S} s; start some with 'dask worker {address}'") from err
        yield client


_QUIET_SCHEDULER = {"dashboard_address": "127.0.0.1:0"}
"""No dashboard; the scheduler's HTTP routes (health, metrics) on a free loopback port, not on
8787, which another cluster may hold."""


def _reason(err: BaseException) -> str:
    return " ".join(str(err).split()) or type(err).__name__


# -- the shared folder --------------------------------------------------------------------------

def _sees(folder: str, probe: str, token: str) -> str:
    """On a worker: '' when ``folder/probe`` holds ``token``, else what this worker sees instead."""
    where = Path(folder)
    if not where.is_dir():
        return "no such folder there"
    try:
        found = (where / probe).read_text(encoding="utf-8")
    except OSError:
        return "the folder there is another one (the client's probe file is not in it)"
    return "" if found == token else "the folder there is another one (the probe file differs)"


def check_shared(client: Client, folder: Path) -> None:
    """Refuse (ClusterError naming ``folder``) unless every worker of ``client`` sees ``folder`` at the
    same path as the same folder: the client writes a probe file with a random token there and each
    worker reads it back. The probe is removed afterwards."""
    folder = Path(folder).absolute()
    token = secrets.token_hex(16)
    probe = f"{PROBE_PREFIX}{os.getpid()}-{token[:8]}"
    try:
        (folder / probe).write_text(token, encoding="utf-8")
    except OSError as err:
        raise ClusterError(f"{folder}: cannot write there ({err.strerror}); the cluster's shared folder "
                           "must be writable") from err
    try:
        seen: dict[str, str] = client.run(_sees, str(folder), probe, token)
    finally:
        with contextlib.suppress(OSError):
            (folder / probe).unlink()
    blind = {worker: why for worker, why in sorted(seen.items()) if why}
    if blind:
        worker, why = next(iter(blind.items()))
        more = f" (and {len(blind) - 1} more)" if len(blind) > 1 else ""
        raise ClusterError(f"{folder}: not visible to Dask worker {worker}{more}: {why}; every worker must "
                           "see this folder at the same path (a shared filesystem)")


# -- the tasks ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Fault:
    """A bad-input error of one task, carried back as its value (so it is not retried)."""

    error: BaseException


@dataclass(frozen=True)
class _Attempt(Generic[T, R]):
    """The task run on a worker: ``work(item)``, a bad-input error returned as a :class:`_Fault`."""

    work: Callable[[T], R]

    def __call__(self, item: T) -> R | _Fault:
        try:
            return self.work(item)
        except RUN_FAULTS as err:
            return _Fault(err)


def task_key(label: str, index: int, work: Callable[[Any], Any], item: object) -> str:
    """The Dask key of one item's task: readable (``label``, index) and the same for the same work and
    item (a digest of both), so that submitting it again names the same task."""
    try:
        digest = hashlib.blake2b(pickle.dumps((work, item), protocol=5), digest_size=8).hexdigest()
    except (pickle.PicklingError, TypeError, AttributeError):
        digest = hashlib.blake2b(repr((work, item)).encode(), digest_size=8).hexdigest()
    return f"workbench-{re.sub(r'[^A-Za-z0-9_.-]+', '_', label)}-{index:06d}-{digest}"


def run_on_cluster(address: str, shared: Path | None, items: Sequence[T], work: Callable[[T], R],
                   settle: Callable[[T, Callable[[], R]], None], label: str = "task") -> None:
    """Run ``work(item)`` for every item on the cluster at ``address`` and ``settle`` each in item order
    (``settle(item, get)``; ``get()`` returns the result or raises the task's error).

    ``shared`` is the folder the tasks write to (checked with :func:`check_shared` first). A task
    whose workers died too often raises ClusterError from ``get`` (that item's failure).
    """
    from distributed import KilledWorker

    with open_client(address) as client:
        kept = _SESSIONS.get(address)
        if shared is not None and (kept is None or str(Path(shared).absolute()) not in kept.checked):
            check_shared(client, shared)
            if kept is not None:
                kept.checked.add(str(Path(shared).absolute()))
        attempt = _Attempt(work)
        futures = [client.submit(attempt, item, key=task_key(label, i, work, item), retries=RETRIES)
                   for i, item in enumerate(items)]

        def getter(item: T, fut: Any) -> Callable[[], R]:
            def get() -> R:
                try:
                    value = fut.result()
                except KilledWorker as err:
                    raise ClusterError(f"{item}: the Dask workers running it died ({_reason(err)})") from err
                if isinstance(value, _Fault):
                    raise value.error
                return value  # type: ignore[no-any-return]
            return get

        try:
            for item, fut in zip(items, futures, strict=True):
                settle(item, getter(item, fut))
        finally:
            client.cancel(futures)  # type: ignore[no-untyped-call]
