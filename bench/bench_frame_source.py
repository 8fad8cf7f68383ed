"""Benchmark of issue 14's frame source: ingest, ``workbench replay`` and ``workbench features`` on the
demo's bags, at a baseline revision (before: replay re-read each bag, decoded the cloud and
recomputed its features) and at this checkout (after: replay reads the target points that ingest
stored; ``features`` re-reads bags through the one frame source).

For each side it ingests the bags (features and push events, ``--jobs 2``) into its own store, then
times ``workbench replay`` (cloud twins of every run, ``--jobs 2``) and ``workbench features
--force`` (``--jobs`` n/a: one process) on that store, alternating the two sides ``--repeats`` times
(each command is a fresh subprocess, the baseline run from a ``git worktree`` of ``--baseline``
through PYTHONPATH). Also times, in one process per side, what replay spends gathering
its cases (``load_case`` of every run: the cloud twin's points). Prints the median wall times and
after/before ratios, and the replay outcome counts of both sides (the twins must agree: same ok /
no_target counts).

Usage: ``python bench/bench_frame_source.py [--bags DIR] [--runs 90] [--baseline REV] [--repeats 3]``.
Without ``--bags`` a campaign of ``--runs`` bags (seed 0, as the demo's) is simulated first.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _run(cmd: list[str], pythonpath: Path | None, cwd: Path) -> tuple[float, str]:
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False, cwd=cwd, env=env)
    wall = time.perf_counter() - t0
    if proc.returncode not in (0, 3):
        sys.stderr.write(proc.stderr[-3000:])
        raise SystemExit(f"{' '.join(cmd)} exited {proc.returncode}")
    return wall, proc.stdout


def _workbench(*args: str) -> list[str]:
    return [sys.executable, "-c", "import sys; from workbench.cli import main; sys.exit(main())", *args]


_LOAD_CASES = """
import sys, time
from workbench.app.perception import PerceptionConfig
from workbench.app.replay import load_case
from workbench.store import Store
store = Store.open(sys.argv[1], readonly=True)
ids = store.run_ids()
load_case(store, ids[0], False, PerceptionConfig())  # imports, caches
t0 = time.perf_counter()
n = sum(load_case(store, r, False, PerceptionConfig()).cloud is not None for r in ids)
print(f"{time.perf_counter() - t0:.3f} {n}")
"""
"""Times what replay spends gathering its cases (the cloud twins' points: a bag read and the features
recomputed before, the stored target points after), in one process, all runs."""


def _outcomes(stdout: str) -> dict[str, int]:
    counts: dict[str, int] = {}
    try:
        rows = json.loads(stdout)
    except ValueError:
        rows = [json.loads(line) for line in stdout.splitlines() if line.strip().startswith("{")]
    if isinstance(rows, dict):
        rows = rows.get("replays", rows.get("outcomes", []))
    for r in rows:
        counts[str(r.get("status"))] = counts.get(str(r.get("status")), 0) + 1
    return counts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bags", type=Path)
    parser.add_argument("--runs", type=int, default=90)
    parser.add_argument("--baseline", default="242151f", help="git revision before the frame source")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--only-cases", action="store_true", help="time only the gathering of the cases")
    args = parser.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="bench-frames-"))
    try:
        base = tmp / "baseline"
        subprocess.run(["git", "worktree", "add", "--detach", str(base), args.baseline], cwd=REPO, check=True,
                       capture_output=True)
        bags = args.bags
        if bags is None:
            bags = tmp / "bags"
            _run(_workbench("simulate", "--runs", str(args.runs), "--out", str(bags), "--jobs", "2",
                            "--seed", "0"), None, REPO)
        sides = {"before": base, "after": None}
        stores = {name: tmp / f"store-{name}" for name in sides}
        times: dict[str, dict[str, list[float]]] = {name: {} for name in sides}
        outcomes: dict[str, dict[str, int]] = {}
        for name, path in sides.items():  # the first command of a side also compiles its numba cache
            wall, _ = _run(_workbench("ingest", str(bags), "--store", str(stores[name]), "--jobs", "2"),
                           path, REPO)
            times[name]["ingest (first, compiles)"] = [wall]
        from workbench.store import Store

        ids = Store.open(stores["after"], readonly=True).run_ids()
        for _ in range(args.repeats):
            for name, path in sides.items():
                commands = [
                    ("replay --jobs 2", _workbench("replay", *ids, "--store", str(stores[name]),
                                                   "--jobs", "2", "--json")),
                    ("features --force", _workbench("features", "--store", str(stores[name]), "--force")),
                    ("replay: gather the cases", [sys.executable, "-c", _LOAD_CASES, str(stores[name])]),
                ]
                for label, cmd in commands[2:] if args.only_cases else commands:
                    wall, out = _run(cmd, path, REPO)
                    if label == "replay: gather the cases":
                        wall = float(out.split()[0])
                    times[name].setdefault(label, []).append(wall)
                    if label == "replay --jobs 2":
                        outcomes[name] = _outcomes(out)
        print(f"bags: {bags}  baseline: {args.baseline}  repeats: {args.repeats}  "
              f"load average: {os.getloadavg()[0]:.2f}")
        print(f"{'command':28s} {'before s':>10s} {'after s':>10s} {'after/before':>13s}")
        for label in times["after"]:
            b, a = statistics.median(times["before"][label]), statistics.median(times["after"][label])
            print(f"{label:28s} {b:10.1f} {a:10.1f} {a / b:13.2f}")
        print(f"replay outcomes before: {outcomes.get('before')}  after: {outcomes.get('after')}")
        return 0
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(tmp / "baseline")], cwd=REPO,
                       check=False, capture_output=True)
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
