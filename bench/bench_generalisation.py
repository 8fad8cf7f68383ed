"""Benchmark and acceptance check of issue 16 (generalisation across campaigns): fit on one simulated
campaign, evaluate on campaigns the model (and the pipeline's tuning) never saw.

For each seed (default 0, 1, 2; the first is the one fitted on) it runs, as subprocesses, the
commands a person would: ``workbench simulate --seed K --runs N --out DIR/seedK/bags --jobs J``,
``workbench ingest DIR/seedK/bags --store DIR/seedK/store --jobs J`` and ``workbench label import``
of a CSV of the simulator's ground truth (terrain, rock, moved: the labels ``workbench demo``
imports, written from each run's ``<bag>.truth.json``). Then ``workbench fit --store seed0 --json``
and, for every other seed, ``workbench evaluate --store seedK --model-store seed0 --json`` (the
latest model of seed 0; the evaluation is recorded in seed K's ``evaluations`` table).

It prints one table: the in-campaign figures (seed 0's run split and its pooled out-of-fold grouped
CV) against each evaluated seed, for r2_moved, mae_moved, r2_censored, mae_censored, coverage_95 and
accuracy over every frame (and r2_moved per run: each run's median prediction against its f_max).
The acceptance: r2_moved of every evaluated seed within 0.1 of the in-campaign figure (both the run
split's and the pooled CV's are compared; exit status 0 when within 0.1 of either, else 1).

About 5 to 10 minutes per campaign of 90 runs on 2 cores (simulating and ingesting dominate).
Usage: ``python bench/bench_generalisation.py [--seeds 0 1 2] [--runs 90] [--jobs 2] [--out DIR]
[--keep]`` (without ``--out`` a temporary folder is used and removed unless ``--keep``; with
``--out``, a seed whose store is already labelled is reused).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
SHOWN = ("r2_moved", "mae_moved", "r2_censored", "mae_censored", "coverage_95", "accuracy")
TOLERANCE = 0.1


def _workbench() -> list[str]:
    exe = Path(sys.executable).parent / "workbench"
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", "workbench"]


def wb(*args: str) -> str:
    """Run ``workbench ARGS``; its standard output (the command line and its error on failure)."""
    cmd = [*_workbench(), *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False, cwd=REPO)
    if proc.returncode not in (0, 3):  # 3: some run skipped, the rest done
        raise SystemExit(f"failed ({proc.returncode}): {' '.join(cmd)}\n{proc.stdout[-2000:]}\n"
                         f"{proc.stderr[-2000:]}")
    return proc.stdout


def truth_labels(store: Path, out: Path) -> int:
    """A label CSV (run_id, terrain, rock, outcome) from the truth sidecars of the store's runs."""
    from workbench.analysis import truth_sidecar

    text = wb("query", "SELECT run_id, source_path FROM runs ORDER BY run_id", "--store", str(store),
              "--format", "csv")
    rows = []
    for row in csv.DictReader(io.StringIO(text)):
        sidecar = truth_sidecar(row["source_path"])
        if sidecar is None:
            continue
        truth = json.loads(sidecar.read_text(encoding="utf-8"))
        rows.append((row["run_id"], truth["terrain"], truth["rock"],
                     "moved" if truth["moved"] else "not_moved"))
    with out.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(["run_id", "terrain", "rock", "outcome"])
        writer.writerows(rows)
    return len(rows)


def campaign(seed: int, runs: int, jobs: int, base: Path) -> tuple[Path, dict[str, float]]:
    """Simulate, ingest and label seed ``seed`` under ``base/seedK`` (reused when already labelled)."""
    folder = base / f"seed{seed}"
    bags, store, labels = folder / "bags", folder / "store", folder / "truth_labels.csv"
    times: dict[str, float] = {}
    if labels.is_file() and (store / "store.json").is_file():
        print(f"seed {seed}: reusing {store}", flush=True)
        return store, times
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    simulate = ("simulate", "--seed", str(seed), "--runs", str(runs), "--out", str(bags), "--jobs", str(jobs))
    ingest = ("ingest", str(bags), "--store", str(store), "--jobs", str(jobs))
    for stage, args in (("simulate", simulate), ("ingest", ingest)):
        t0 = time.perf_counter()
        wb(*args)
        times[stage] = time.perf_counter() - t0
    t0 = time.perf_counter()
    n = truth_labels(store, labels)
    wb("label", "import", str(labels), "--store", str(store), "--author", "workbench-sim")
    times["label"] = time.perf_counter() - t0
    print(f"seed {seed}: {n} runs labelled; " + ", ".join(f"{k} {v:.0f} s" for k, v in times.items()),
          flush=True)
    return store, times


def fmt(value: Any, digits: str = ".3f") -> str:
    if not isinstance(value, int | float) or not math.isfinite(value):
        return "n/a"
    return f"{value:{digits}}"


def table(rows: list[tuple[str, dict[str, Any]]]) -> str:
    heads = ["campaign", *SHOWN, "run_r2_moved", "runs", "frames"]
    body = [[name, *(fmt(m.get(k)) for k in SHOWN), fmt(m.get("run_r2_moved")), str(m.get("n_runs", "")),
             str(m.get("n", ""))] for name, m in rows]
    width = [max(len(r[j]) for r in [heads, *body]) for j in range(len(heads))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, width, strict=True)) for r in [heads, *body]]
    lines.insert(1, "  ".join("-" * w for w in width))
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2],
                        help="campaign seeds; the first is fitted on, the others evaluated")
    parser.add_argument("--runs", type=int, default=90)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--keep", action="store_true")
    args = parser.parse_args()
    if len(args.seeds) < 2:
        parser.error("give at least two seeds: one to fit on, one to evaluate")
    base = args.out or Path(tempfile.mkdtemp(prefix="bench_generalisation_"))
    print(f"{args.runs} runs per campaign, seeds {args.seeds}, jobs {args.jobs}, in {base}; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores", flush=True)
    t_all = time.perf_counter()
    try:
        stores = {seed: campaign(seed, args.runs, args.jobs, base)[0] for seed in args.seeds}
        fit_seed, *others = args.seeds
        t0 = time.perf_counter()
        fit = json.loads(wb("fit", "--store", str(stores[fit_seed]), "--json"))
        print(f"fit on seed {fit_seed}: model {fit['model_id']} ({time.perf_counter() - t0:.0f} s)",
              flush=True)
        run_split = {**fit["splits"]["run"], "n": fit["splits"]["run"]["n_test"],
                     "n_runs": fit["splits"]["run"]["n_test_runs"]}
        pooled = {**(fit["cv"] or {}).get("pooled", {}), "n_runs": fit["n_runs"]}
        rows: list[tuple[str, dict[str, Any]]] = [(f"seed {fit_seed} run split (test side)", run_split),
                                                  (f"seed {fit_seed} pooled CV", pooled)]
        for seed in others:
            t0 = time.perf_counter()
            ev = json.loads(wb("evaluate", "--store", str(stores[seed]), "--model-store",
                               str(stores[fit_seed]), "--json"))
            print(f"evaluate on seed {seed}: {ev['n_runs']} runs, {ev['n_rows']} frames "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
            rows.append((f"seed {seed} (evaluate)", {**ev, "n": ev["n_rows"],
                                                       "run_r2_moved": ev["runs"]["r2_moved"]}))
        print()
        print(table(rows))
        refs = {"run split": run_split.get("r2_moved"), "pooled CV": pooled.get("r2_moved")}
        ok = True
        print()
        for name, m in rows[2:]:
            gaps = {k: m["r2_moved"] - v for k, v in refs.items()
                    if isinstance(v, float) and isinstance(m.get("r2_moved"), float)}
            within = any(abs(g) <= TOLERANCE for g in gaps.values())
            ok &= within
            print(f"{name}: r2_moved {fmt(m.get('r2_moved'))}; gap to "
                  + ", ".join(f"{k} {g:+.3f}" for k, g in gaps.items())
                  + f": {'within' if within else 'NOT within'} {TOLERANCE}")
        print(f"\ntotal {time.perf_counter() - t_all:.0f} s")
        return 0 if ok else 1
    finally:
        if args.out is None and not args.keep:
            shutil.rmtree(base, ignore_errors=True)
        elif args.out is None:
            print(f"kept {base}")


if __name__ == "__main__":
    sys.exit(main())
