"""Ensemble replay speed: seconds per push for K twins, and what recording every step costs.

Issue 17 asks K = 16 twins in at most 4 s per push on 2 cores. Two runs of the seed-0 campaign are
simulated in memory (run 6: flat ground, rock 0, held at the force cap; run 10: flat, rock 4, slides)
and replayed from the ground truth:

* the push loop alone, recording every field each step (before) against recording the time and
  force only (what a replay compares; ``PushTwin.push(force_only=True)``), alternated in the same
  process, median of ``--repeat``, and their ratio;
* ``replay_ensemble`` with ``--k`` twins (one compiled model, reset between members), seconds per
  push in one process; on 2 cores ``replay --jobs 2`` gives each worker a run, so the campaign's
  wall time per push is about half of that (the runs are independent).

Usage: ``python bench/bench_ensemble.py [--k 16] [--repeat 5]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "replay"))

from replaycases import experiment, truth_case

from workbench.replay import ReplayParams, replay_ensemble
from workbench.replay.session import outcome_maker, prepare_twin, push_command
from workbench.twin import PushTwin

MU = 0.4


def _loop(case, params: ReplayParams, repeat: int) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    spec, _ = prepare_twin(case, params, outcome_maker(case, 0.0))  # type: ignore[misc]
    full, light = [], []
    with PushTwin(spec.ground, spec.rock, params.physics, params.arm) as twin:
        for _ in range(repeat):
            for force_only, times in ((False, full), (True, light)):
                twin.reset()
                twin.place_rock(spec.position_m, spec.quat_xyzw)
                command = push_command(case.log, spec, twin, params)
                twin.place_arm(command.frame)
                t = time.perf_counter()
                twin.push(command.targets_m, record_every=1, force_only=force_only)
                times.append(time.perf_counter() - t)
    return statistics.median(full), statistics.median(light)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--k", type=int, default=16, help="twins per push (default 16)")
    parser.add_argument("--repeat", type=int, default=5, help="push loops timed per variant")
    args = parser.parse_args()
    params = ReplayParams().with_values({"physics.mu_static": MU})
    print(f"{'run':<22} {'steps':>6} {'loop all (s)':>12} {'loop force (s)':>14} {'ratio':>6} "
          f"{'K':>3} {'ensemble s/push':>15} {'s/twin':>7}")
    for index in (6, 10):
        result = experiment(index, mu=MU)
        case = truth_case(result)
        full, light = _loop(case, params, args.repeat)
        t = time.perf_counter()
        out = replay_ensemble(case, params, args.k, seed=0)
        wall = time.perf_counter() - t
        steps = len(case.log.wrench_ns)
        print(f"{result.name:<22} {steps:>6} {full:>12.3f} {light:>14.3f} {light / full:>6.2f} "
              f"{args.k:>3} {wall:>15.2f} {wall / args.k:>7.3f}  ({out.status}, moved {out.moved_sim})")
    print("one process; with replay --jobs 2 on 2 cores the campaign's wall time per push is about half")


if __name__ == "__main__":
    main()
