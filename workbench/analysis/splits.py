"""Train/test splits: ``random`` (the study's frame shuffle) and ``run`` (grouped by run), and
grouped k-fold cross-validation.

Frames of one run share one label (the run's f_max) and nearly the same features, so a random
split puts near-copies of test rows into the training set and overstates the skill on new rocks;
the ``run`` split keeps every run on one side.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from workbench.analysis.config import SplitKind
from workbench.core.errors import AnalysisError

__all__ = ["grouped_folds", "split_indices"]

IndexArray = npt.NDArray[np.intp]


def split_indices(kind: SplitKind, groups: npt.ArrayLike, test_size: float, seed: int
                  ) -> tuple[IndexArray, IndexArray]:
    """``(train, test)`` row indices. ``groups`` (n,): run code of each row. ``test_size``: share of
    rows (``random``) or of runs (``run``), rounded, with at least one on each side."""
    from sklearn.model_selection import GroupShuffleSplit, ShuffleSplit

    g = np.asarray(groups)
    n = g.shape[0]
    if n < 2:
        raise AnalysisError(f"need at least 2 rows to split; got {n}")
    if kind == "random":
        splitter = ShuffleSplit(n_splits=1, test_size=_n_test(test_size, n), random_state=seed)
        train, test = next(splitter.split(np.zeros((n, 1))))
    elif kind == "run":
        n_runs = np.unique(g).size
        if n_runs < 2:
            raise AnalysisError(f"the run split needs at least 2 runs; the dataset has {n_runs}")
        splitter = GroupShuffleSplit(n_splits=1, test_size=_n_test(test_size, n_runs), random_state=seed)
        train, test = next(splitter.split(np.zeros((n, 1)), groups=g))
    else:
        raise AnalysisError(f"unknown split {kind!r} (splits: run, random)")
    return np.asarray(train, dtype=np.intp), np.asarray(test, dtype=np.intp)


def _n_test(test_size: float, n: int) -> int:
    """Test-side count for a share of ``n``: rounded, and at least one on each side."""
    return min(max(1, round(test_size * n)), n - 1)


def grouped_folds(groups: npt.ArrayLike, k: int, seed: int) -> list[tuple[IndexArray, IndexArray]]:
    """``k`` folds of ``(train, test)`` indices with every run in exactly one test fold (k is cut to
    the number of runs)."""
    from sklearn.model_selection import GroupKFold

    g = np.asarray(groups)
    n_runs = np.unique(g).size
    k = min(k, n_runs)
    if k < 2:
        raise AnalysisError(f"grouped cross-validation needs at least 2 runs; the dataset has {n_runs}")
    folds = GroupKFold(n_splits=k, shuffle=True, random_state=seed)
    return [(np.asarray(a, dtype=np.intp), np.asarray(b, dtype=np.intp))
            for a, b in folds.split(np.zeros((g.shape[0], 1)), groups=g)]
