"""Benchmark: replays per second of ``workbench replay`` (target: one replay per 2 s per core).

Simulates a small campaign in memory (no bag), then replays every run against its truth twin and
against nothing else (the replay layer only: twin build, push, comparison), one after another on
one core. Prints seconds per replay and replays per second.

Usage: ``python bench/bench_replay.py [--runs 6] [--seed 0]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "replay"))

from replaycases import experiment, truth_case

from workbench.replay import ReplayParams, replay_case


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    cases = [truth_case(experiment(i, seed=args.seed)) for i in range(args.runs)]
    params = ReplayParams()
    times = []
    for case in cases:
        t = time.perf_counter()
        out = replay_case(case, params)
        times.append(time.perf_counter() - t)
        print(f"{case.run_id:28} {out.status:9} {times[-1]:.3f} s")
    per = statistics.mean(times)
    print(f"mean {per:.3f} s per replay, {1.0 / per:.2f} replays/s on one core "
          f"(target >= 0.5 replays/s per core): {'met' if per <= 2.0 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
