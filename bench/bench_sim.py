"""Benchmark: simulated campaign speed (the study's 90 experiments with --jobs 2 in under 5 minutes).

Prints the median seconds per experiment on one core, the campaign's wall time with ``--jobs 2``,
and the speed-up of two jobs over one (measured on the same runs in this process).

Usage: ``python bench/bench_sim.py [--runs 90] [--single 6]``.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path


def main() -> None:
    from workbench.sim import SimConfig, simulate_campaign

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=90)
    ap.add_argument("--single", type=int, default=6, help="runs timed one by one on one core")
    ap.add_argument("--format", default="ros2-mcap")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="wb-sim-"))
    cfg = SimConfig()
    one = []
    for i in range(args.single):
        t = time.perf_counter()
        simulate_campaign(1, work / f"one{i}", args.format, seed=i, config=cfg, jobs=1)
        one.append(time.perf_counter() - t)
    t = time.perf_counter()
    paths = simulate_campaign(args.runs, work / "campaign", args.format, seed=0, config=cfg, jobs=2)
    wall = time.perf_counter() - t
    size = sum(f.stat().st_size for p in paths for f in ([p] if p.is_file() else p.rglob("*")))
    per = statistics.median(one)
    print(f"one experiment on one core: median {per:.2f} s over {args.single}")
    print(f"{args.runs}-run campaign, --jobs 2: {wall:.1f} s wall (target < 300 s), "
          f"{size / 1e6:.0f} MB of bags; speed-up over one job {per * args.runs / wall:.2f}x")
    shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
