"""Issue 17's acceptance on six runs: K = 16 truth twins per run (the 90-run figures are in the note).

Runs 6, 7 (flat ground, rocks 0 and 1: held at the simulator's friction 0.4) and 4, 9, 10, 11
(uphill rock 4 and flat rocks 3 to 5: they slide) of the seed-0 campaign, simulated in memory.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from replaycases import experiment, truth_case

from workbench.replay import ReplayOutcome, ReplayParams, replay_ensemble

pytestmark = pytest.mark.slow

MU = 0.4  # the simulator's default static friction (kinetic 3/4 of it): the nominal twin's too
HELD, MOVED = (6, 7), (4, 9, 10, 11)


@functools.lru_cache(maxsize=8)
def _outcome(index: int) -> ReplayOutcome:
    case = truth_case(experiment(index, mu=MU, seed=0))
    return replay_ensemble(case, ReplayParams().with_values({"physics.mu_static": MU}), 16, seed=0)


def test_the_six_runs_are_the_held_and_moved_pushes_the_test_means() -> None:
    assert [bool(experiment(i, mu=MU).truth["moved"]) for i in HELD] == [False, False]
    assert [bool(experiment(i, mu=MU).truth["moved"]) for i in MOVED] == [True] * 4


@pytest.mark.parametrize("index", HELD)
def test_a_held_push_replays_within_3_percent(index: int) -> None:
    out = _outcome(index)
    assert out.status == "ok", out.message
    assert out.comparison is not None
    assert out.comparison.nrmse_50ms < 0.03


def test_moved_pushes_lie_inside_the_band_and_every_p_moved_is_on_the_right_side() -> None:
    outs = {i: _outcome(i) for i in HELD + MOVED}
    assert all(o.status == "ok" and o.ensemble is not None for o in outs.values())
    coverage = [outs[i].ensemble.band_coverage for i in MOVED]  # type: ignore[union-attr]
    assert float(np.median(coverage)) >= 0.75, coverage
    # The band is not inflated to get there: a few newtons wide, not the whole force range.
    widths = [outs[i].ensemble.band_width_n for i in MOVED]  # type: ignore[union-attr]
    assert float(np.mean(widths)) < 5.0, widths
    for i, o in outs.items():
        assert o.ensemble is not None
        assert (o.ensemble.p_moved > 0.5) == (i in MOVED), (i, o.ensemble.p_moved)
