"""The replayed force has no bursts of step-to-step oscillation where the log is smooth.

Issue 8 saw bands of +-3 N in the 1 ms replay traces of moved pushes (runs 3, 4, 9 and 10 of seed 0),
coming from the command rebuilt from the logged poses (driven by the simulator's own command the
odd/even-step difference stayed under 0.2 N). With today's rebuilt command (the deflection from the
tared force and the tool's speed, smoothed over 50 ms) the difference is under 0.05 N on those runs
(issue 17's note); this guards it on two of them.
"""

from __future__ import annotations

import numpy as np
import pytest
from replaycases import experiment, truth_case

from workbench.replay import ReplayParams
from workbench.replay.session import drive_push, outcome_maker, prepare_twin, push_command
from workbench.twin import PushTwin


@pytest.mark.parametrize("index", [4, 10])
def test_a_moved_push_replays_without_step_to_step_oscillation(index: int) -> None:
    case = truth_case(experiment(index, mu=0.4, seed=0))
    params = ReplayParams()
    prep = prepare_twin(case, params, outcome_maker(case, 0.0))
    assert not hasattr(prep, "status")
    spec, _ = prep  # type: ignore[misc]
    with PushTwin(spec.ground, spec.rock, params.physics, params.arm) as twin:
        twin.place_rock(spec.position_m, spec.quat_xyzw)
        trace, moved_m = drive_push(twin, push_command(case.log, spec, twin, params))
    assert moved_m > params.arm.moved_threshold_m  # a push that slides: where the bursts were
    fx = trace.force_n[:, 0]
    second = np.abs(fx[1:-1] - 0.5 * (fx[:-2] + fx[2:]))
    assert float(second.max()) < 0.5
