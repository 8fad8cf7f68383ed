"""One run's failure is that run's warning: the errors a per-run step may turn into a skipped run.

Every stage that loops over runs (push events, features, dataset, fit, predict, report, replay)
catches :data:`RUN_FAULTS` around the work of one run, records a :class:`SkippedRun` with the reason
and goes on with the next run. Besides the workbench's own errors these are the exceptions numeric
code raises on data it cannot handle (an index out of range, a singular matrix, an overflow): at
this per-run boundary only they become a failure of that run, named by type and message. Errors
that are not about one run's data (``KeyboardInterrupt``, ``MemoryError``, ``OSError`` of the store,
a programming ``TypeError``) pass through.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Final

import numpy as np

from workbench.core import WorkbenchError

__all__ = ["RUN_FAULTS", "SkippedRun", "fault_reason", "skipped_from"]

RUN_FAULTS: Final[tuple[type[Exception], ...]] = (
    WorkbenchError,
    ValueError,
    LookupError,
    ArithmeticError,
    np.linalg.LinAlgError,
)
"""Exceptions that, raised while one run is processed, cost that run only."""


def fault_reason(err: BaseException) -> str:
    """One line saying why a run failed: a workbench error's message, else ``Type: message``."""
    text = " ".join(str(err).split())
    if isinstance(err, WorkbenchError):
        return text or type(err).__name__
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


@dataclass(frozen=True)
class SkippedRun:
    """A run a stage left out: its id (or, for a bag that never became a run, its path), the stage
    (``push_events``, ``features``, ``dataset``, ``fit``, ``predict``, ``report``, ``replay``) and why."""

    run_id: str
    stage: str
    reason: str

    def as_dict(self) -> dict[str, str]:
        return {"run_id": self.run_id, "stage": self.stage, "reason": self.reason}


def skipped_from(stage: str, reasons: Mapping[str, str] | Iterable[tuple[str, str]]
                 ) -> tuple[SkippedRun, ...]:
    """:class:`SkippedRun` records of ``stage`` from run id -> reason pairs, in run id order."""
    pairs = reasons.items() if isinstance(reasons, Mapping) else reasons
    return tuple(SkippedRun(r, stage, why) for r, why in sorted(pairs))
