"""Feedback while a command works: Rich progress bars in a terminal, plain lines when piped.

A command wraps its use case in ``with feedback():``. The use case's tasks
(:func:`workbench.core.progress.task`: ingest of N bags, features of N runs, the report's figures,
...) show as bars on standard error when both standard output and standard error are a terminal;
every result line the command prints (``ok ... run=...``) appears as each item finishes, above the
bars in a terminal and flushed at once when piped, so ``workbench ingest ... | tee log`` shows each
bag as it is stored. A command whose use case prints nothing per item asks for ``item_lines``: the
listener then prints one line per finished item (``replay  3/90  sim_flat_rock2_run003 ok``).

``WORKBENCH_PROGRESS=0`` turns the bars off in a terminal, ``=1`` turns them on even when piped.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Collection, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

from workbench.cli.cmdline import echo
from workbench.core.progress import listening

if TYPE_CHECKING:
    from rich.progress import Progress, TaskID

__all__ = ["LineListener", "feedback", "use_bars"]


def use_bars() -> bool:
    """Whether to draw bars: both output streams are a terminal that can draw (not ``TERM=dumb``),
    unless ``WORKBENCH_PROGRESS`` says otherwise."""
    forced = os.environ.get("WORKBENCH_PROGRESS", "")
    if forced in ("0", "1"):
        return forced == "1"
    if os.environ.get("TERM") == "dumb":
        return False
    return sys.stdout.isatty() and sys.stderr.isatty()


class LineListener:
    """The listener of a piped command (and the line half of a terminal's): one line per finished
    item of every task (``item_lines`` True) or of the tasks named in ``item_lines``; silent for
    the others (the command prints its own lines for those). Only the outermost task is shown: a
    task begun inside another (the push events of the one bag being ingested) is part of its item."""

    def __init__(self, item_lines: bool | Collection[str], err: bool = False) -> None:
        self.item_lines, self.err = item_lines, err
        self._tasks: list[tuple[str, int | None, int]] = []

    def begin(self, what: str, total: int | None) -> None:
        self._tasks.append((what, total, 0))

    @property
    def shown(self) -> bool:
        """Whether the task now running is the outermost one (the one shown)."""
        return len(self._tasks) == 1

    def advance(self, item: str) -> None:
        if not self.shown:
            return
        what, total, done = self._tasks[0]
        done += 1
        self._tasks[0] = (what, total, done)
        if self.item_lines is True or (self.item_lines and what in self.item_lines):
            count = f"{done}/{total}" if total is not None else str(done)
            echo(f"{what:10} {count:>7}  {item}", err=self.err)

    def end(self) -> None:
        if self._tasks:
            self._tasks.pop()


class BarListener(LineListener):
    """A terminal's listener: a Rich bar per task on standard error, with the lines above it."""

    def __init__(self, item_lines: bool | Collection[str], err: bool, progress: Progress) -> None:
        super().__init__(item_lines, err)
        self.progress = progress
        self._id: TaskID | None = None

    def begin(self, what: str, total: int | None) -> None:
        super().begin(what, total)
        if self.shown:
            self._id = self.progress.add_task(what, total=total)

    def advance(self, item: str) -> None:
        if self.shown and self._id is not None:
            self.progress.advance(self._id)
        super().advance(item)

    def end(self) -> None:
        if self.shown and self._id is not None:
            task = next(t for t in self.progress.tasks if t.id == self._id)
            if task.total is None:  # an open-ended task is done when it ends
                self.progress.update(self._id, total=task.completed)
        super().end()


@contextmanager
def feedback(*, item_lines: bool | Collection[str] = False, err: bool = False, bars: bool | None = None
             ) -> Iterator[LineListener]:
    """Report the progress of the work inside the block (see the module's description); ``err``
    prints the item lines on standard error (when standard output carries data, e.g. ``--json``)."""
    if not (use_bars() if bars is None else bars):
        with listening(LineListener(item_lines, err)) as listener:
            yield listener  # type: ignore[misc]
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    console = Console(file=sys.stderr)
    progress = Progress(TextColumn("{task.description:>12}"), BarColumn(), MofNCompleteColumn(),
                        TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn(), console=console,
                        redirect_stdout=True, redirect_stderr=True)
    with progress, listening(BarListener(item_lines, err, progress)) as listener:
        yield listener  # type: ignore[misc]
