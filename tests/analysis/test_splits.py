"""Splits: the run split never puts frames of one run on both sides; the random split does, and a
test shows how much that flatters a flexible model."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.analysis import FitConfig, Matrices, evaluate_split, grouped_folds, split_indices
from workbench.core.errors import AnalysisError


@settings(max_examples=60, deadline=None)
@given(sizes=st.lists(st.integers(1, 30), min_size=2, max_size=40), seed=st.integers(0, 2**31 - 1),
       test_size=st.floats(0.1, 0.9))
def test_the_run_split_never_shares_a_run_between_train_and_test(sizes: list[int], seed: int,
                                                                 test_size: float) -> None:
    groups = np.repeat(np.arange(len(sizes)), sizes)
    train, test = split_indices("run", groups, test_size, seed)
    assert set(groups[train]).isdisjoint(groups[test])
    assert sorted(np.concatenate([train, test]).tolist()) == list(range(groups.size))
    assert train.size > 0
    assert test.size > 0


def test_grouped_folds_put_every_run_in_exactly_one_test_fold() -> None:
    groups = np.repeat(np.arange(13), 7)
    folds = grouped_folds(groups, 5, seed=3)
    assert len(folds) == 5
    seen: list[int] = []
    for train, test in folds:
        assert set(groups[train]).isdisjoint(groups[test])
        seen += sorted(set(groups[test].tolist()))
    assert sorted(seen) == list(range(13))
    assert len(grouped_folds(groups[:14], 5, seed=0)) == 2  # cut to the number of runs


def test_splitting_needs_two_runs() -> None:
    with pytest.raises(AnalysisError, match="at least 2 runs"):
        split_indices("run", np.zeros(10, dtype=int), 0.3, 0)
    with pytest.raises(AnalysisError, match="at least 2 runs"):
        grouped_folds(np.zeros(10, dtype=int), 3, 0)


def test_the_random_split_leaks_frames_of_test_runs_into_training() -> None:
    # Each run has its own look (features) and one label, but the label does not follow from the
    # look: nothing can be learnt that carries over to a new run. The random split still scores a
    # flexible model highly, because the test frames' siblings are in the training set.
    rng = np.random.default_rng(11)
    n_runs, frames = 40, 15
    looks = rng.normal(size=(n_runs, 4))
    labels = rng.uniform(5.0, 35.0, size=n_runs)
    x = np.repeat(looks, frames, axis=0) + 0.02 * rng.normal(size=(n_runs * frames, 4))
    y = np.repeat(labels, frames)
    groups = np.repeat(np.arange(n_runs), frames)
    data = Matrices(x, y, groups, np.ones(y.size, dtype=bool))
    cfg = FitConfig(estimator="gaussian_process", features=("cx", "cy", "cz", "dx"), seed=0)
    leaky = evaluate_split("random", data, cfg)
    honest = evaluate_split("run", data, cfg)
    assert leaky.shared_runs == n_runs  # every run is on both sides
    assert honest.shared_runs == 0
    assert leaky.metrics["r2"] > 0.9
    assert honest.metrics["r2"] < 0.2
