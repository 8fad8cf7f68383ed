"""How a use case ended, as one word the CLI turns into an exit status.

``ok``: everything was done. ``partial``: the work finished but some input was damaged and only
partly read, or some run was left out (skipped) with its reason. ``failed``: some input could not be
used at all, or nothing was done. The rules live here, next to the results they read, so that the
command line only maps the word to a number (0, 3, 1).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    from workbench.app.faults import SkippedRun
    from workbench.app.ingest import IngestResult

__all__ = ["Outcome", "ingest_outcome", "skipped_outcome"]

Outcome = Literal["ok", "partial", "failed"]


def skipped_outcome(skipped: Sequence[SkippedRun], n_done: int | None = None) -> Outcome:
    """``ok`` when no run was skipped, ``failed`` when every run was (``n_done`` is 0), else ``partial``."""
    if not skipped:
        return "ok"
    return "failed" if n_done == 0 else "partial"


def ingest_outcome(results: Sequence[IngestResult], *, skipped: Sequence[SkippedRun] = (),
                   warnings_partial: bool = False) -> Outcome:
    """``failed`` when an input could not be ingested; ``partial`` when one was damaged (or, with
    ``warnings_partial``, stored with warnings) or a later stage skipped a run; else ``ok``."""
    if any(r.status == "failed" for r in results):
        return "failed"
    if skipped or any(r.status == "damaged" or (warnings_partial and r.warnings) for r in results):
        return "partial"
    return "ok"
