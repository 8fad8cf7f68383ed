"""Progress of long work, told to whoever listens: the command line's bars and per-item lines.

Use cases and renderers announce their work with :func:`task` (what, how many items) and call the
returned ``advance(item)`` as each item is done; with no listener installed (a library call, a
test) that costs nothing and prints nothing. The command line installs a listener with
:func:`listening` for the length of one command (a context variable, so threads and nested calls
see the same one).

Only the process that runs the command reports: pool workers have no listener, and the loop that
collects their results (:func:`workbench.app.runloop.run_each`) advances the task as each result
comes back.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from typing import Protocol

__all__ = ["ProgressListener", "listening", "task"]


class ProgressListener(Protocol):
    """What a listener hears: a task begins (``total`` items; ``None`` when unknown), items are
    done one by one (``item``: a short description of what was done, e.g. a bag name and status),
    and the task ends (also when it failed)."""

    def begin(self, what: str, total: int | None) -> None: ...

    def advance(self, item: str) -> None: ...

    def end(self) -> None: ...


_LISTENER: ContextVar[ProgressListener | None] = ContextVar("workbench_progress", default=None)


@contextmanager
def listening(listener: ProgressListener) -> Iterator[ProgressListener]:
    """Install ``listener`` for the work done inside the block."""
    token = _LISTENER.set(listener)
    try:
        yield listener
    finally:
        _LISTENER.reset(token)


def _ignore(_item: str) -> None:
    return None


@contextmanager
def task(what: str, total: int | None) -> Iterator[Callable[[str], None]]:
    """Announce ``total`` items of ``what`` to the listener; yields ``advance(item)``, to call as
    each item is done (a no-op without a listener)."""
    listener = _LISTENER.get()
    if listener is None:
        yield _ignore
        return
    listener.begin(what, total)
    try:
        yield listener.advance
    finally:
        listener.end()
