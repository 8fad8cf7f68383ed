"""Whether the data can support a fit, and the warnings a fit and its evaluation collect.

A fit always runs when it can; what this module adds is the plain statement of why its numbers may
mean little: too few runs for the features (frames of one run share its f_max, so the sample is
the runs, not the frames), an evaluation that holds out only a run or two, collinear features, and
the warnings the estimators raise while fitting (a :class:`FitWarning`, a numerical problem).
:func:`collect_warnings` turns the latter into one line each, so the command prints sentences
rather than raw ``RuntimeWarning`` tracebacks.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from workbench.analysis.matrix import Matrices

__all__ = ["MIN_RUNS_PER_FEATURE", "MIN_TEST_RUNS", "Adequacy", "FitWarning", "WarningLog", "adequacy",
           "collect_warnings", "collinearity_warning", "holdout_warning"]

MIN_RUNS_PER_FEATURE: Final = 5
"""Fewer runs than this per feature (or fewer runs with an exact f_max than coefficients plus two)
and the fit is reported as resting on too little data."""
MIN_TEST_RUNS: Final = 5
"""A split or cross-validation fold that tests fewer runs than this gives metrics that change a lot
with which runs are held out."""
_PASS_THROUGH: Final = (DeprecationWarning, PendingDeprecationWarning, FutureWarning, ImportWarning)


class FitWarning(UserWarning):
    """A fit that ran but whose result deserves doubt (for example, the exact targets were fitted
    exactly: too few rows for the features)."""


@dataclass(frozen=True)
class Adequacy:
    """How much data a fit had: runs, runs with an exact f_max (the others held: lower bounds),
    frames (rows) and features. ``enough``: at least :data:`MIN_RUNS_PER_FEATURE` runs per feature
    and at least ``n_features + 2`` exact runs (one per coefficient, the intercept and the noise)."""

    n_runs: int
    n_exact_runs: int
    n_rows: int
    features: tuple[str, ...]

    @property
    def runs_per_feature(self) -> float:
        return self.n_runs / len(self.features)

    @property
    def enough(self) -> bool:
        d = len(self.features)
        return self.n_runs >= MIN_RUNS_PER_FEATURE * d and self.n_exact_runs >= d + 2

    def as_dict(self) -> dict[str, Any]:
        return {"n_runs": self.n_runs, "n_exact_runs": self.n_exact_runs, "n_rows": self.n_rows,
                "n_features": len(self.features), "runs_per_feature": self.runs_per_feature,
                "min_runs_per_feature": MIN_RUNS_PER_FEATURE, "enough": self.enough}

    def warning(self) -> str:
        """One line saying why the data cannot support the features ('' when it can)."""
        if self.enough:
            return ""
        d = len(self.features)
        held = self.n_runs - self.n_exact_runs
        exact = f" ({self.n_exact_runs} with an exact f_max, {held} held: lower bounds only)" if held else ""
        return (f"too few runs for the features: {self.n_runs} runs{exact} for {d} feature(s) "
                f"({', '.join(self.features)}) is {self.runs_per_feature:.1f} per feature; a fit needs "
                f"at least {MIN_RUNS_PER_FEATURE} runs per feature ({MIN_RUNS_PER_FEATURE * d}) and {d + 2} "
                f"with an exact f_max. Runs count, not the {self.n_rows} frames (a run's frames share its "
                "f_max), so the coefficients, predictions and metrics rest on too little data: record more "
                "runs or name fewer features in [model] features")


def adequacy(data: Matrices, features: Sequence[str]) -> Adequacy:
    """The :class:`Adequacy` of fitting ``features`` on the rows of ``data``."""
    runs = np.unique(data.groups)
    exact = runs if data.censored is None else np.unique(data.groups[~data.censored])
    return Adequacy(int(runs.size), int(exact.size), int(data.groups.size), tuple(features))


def holdout_warning(split_test_runs: int | None, fold_test_runs: Sequence[int]) -> str:
    """One line when the run split (``split_test_runs`` runs on its test side; None: not computed)
    or a cross-validation fold (``fold_test_runs``: runs per test fold) tests fewer than
    :data:`MIN_TEST_RUNS` runs ('' otherwise)."""
    parts = []
    if split_test_runs is not None and split_test_runs < MIN_TEST_RUNS:
        parts.append(f"the run split tests {split_test_runs} run(s)")
    if fold_test_runs and min(fold_test_runs) < MIN_TEST_RUNS:
        lo, hi = min(fold_test_runs), max(fold_test_runs)
        each = f"{lo}" if lo == hi else f"{lo} to {hi}"
        parts.append(f"the {len(fold_test_runs)} cross-validation folds test {each} run(s) each")
    if not parts:
        return ""
    return (f"few runs held out: {' and '.join(parts)} (fewer than {MIN_TEST_RUNS}), so the metrics change "
            "a lot with which runs are held out")


def collinearity_warning(vifs: Mapping[str, float | None], threshold: float) -> str:
    """One line naming the features whose variance inflation factor exceeds ``threshold`` ('' if
    none; a VIF of 1e12 or more, the stand-in for inf, is printed as inf)."""
    high = [(n, float(v)) for n, v in vifs.items() if isinstance(v, float) and v > threshold]
    if not high:
        return ""
    listed = ", ".join(f"{n} {v:.0f}" if v < 1e12 else f"{n} inf" for n, v in high)
    return (f"collinear features (VIF > {threshold:.0f}): {listed}; the fit and its predictions stand, but "
            "how the effect is shared among them (each one's sign) is not determined")


class WarningLog:
    """Warnings raised while fitting, one line per distinct message with the fits that raised it."""

    def __init__(self) -> None:
        self._where: dict[str, list[str]] = {}

    def add(self, message: str, where: str) -> None:
        places = self._where.setdefault(" ".join(message.split()), [])
        if where not in places:
            places.append(where)

    def lines(self) -> tuple[str, ...]:
        return tuple(f"{msg} ({', '.join(places)})" if places != [""] else msg
                     for msg, places in self._where.items())


@contextmanager
def collect_warnings(log: WarningLog, where: str) -> Iterator[None]:
    """Record the warnings raised inside into ``log`` as lines for the fit named ``where`` (a
    :class:`FitWarning` or a library's warning: its message; a numerical ``RuntimeWarning``: what
    and where). Deprecation and future warnings are passed on unchanged."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    for w in caught:
        if issubclass(w.category, _PASS_THROUGH):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        elif issubclass(w.category, RuntimeWarning):
            log.add(f"numerical problem while fitting: {w.message} (at {w.filename}:{w.lineno})", where)
        else:
            log.add(str(w.message), where)
