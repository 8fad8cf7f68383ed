"""How a command shows the runs its stage left out: one ``SKIPPED <run> <reason>`` line each (on
standard error, so ``--json`` output stays one JSON document) and exit status 3."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from workbench.app.outcome import skipped_outcome
from workbench.cli.common import echo_err, exit_status

if TYPE_CHECKING:
    from workbench.app.faults import SkippedRun

__all__ = ["echo_skipped", "skipped_status"]


def echo_skipped(skipped: Sequence[SkippedRun]) -> None:
    """Print one ``SKIPPED <run> <reason>`` line per skipped run to standard error."""
    for s in skipped:
        echo_err(f"SKIPPED {s.run_id} {' '.join(s.reason.split())}")


def skipped_status(skipped: Sequence[SkippedRun], n_done: int | None = None) -> int:
    """0 when nothing was skipped, 3 when some run was, 1 when every run was (``n_done`` is 0)."""
    return exit_status(skipped_outcome(skipped, n_done))
