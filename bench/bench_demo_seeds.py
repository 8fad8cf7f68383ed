"""Benchmark and acceptance check of issue 13: ``workbench demo --seed S`` ends with a report for
every seed.

For each seed (default 0 to 4) it runs, as a subprocess, ``workbench demo --seed S --runs 90
--out <tmp>/seedS --jobs 2`` and prints one block per seed: the exit status, the wall time, the
demo's stage times, the runs some stage skipped (the model file's ``skipped_runs``, the report's
``data/skipped_runs.csv``, and ingest lines that are FAILED / DAMAGED or say a push detection
failed), whether ``report.html`` and ``report.pdf`` exist, and the model's headline metrics; then
one summary table. Exit status 0 when every seed ended with both report files, else 1.

A demo takes about 2 minutes per seed on a quiet machine (simulating 90 runs dominates); the load
average is printed because the machine may be shared.

Usage: ``python bench/bench_demo_seeds.py [--seeds 0 1 2 3 4] [--runs 90] [--jobs 2] [--out DIR]
[--keep]`` (without ``--out`` a temporary folder is used and removed unless ``--keep``).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
HEADLINE = ("r2", "mae", "rmse", "coverage_95", "accuracy", "f1")


@dataclass
class SeedResult:
    seed: int
    status: int
    wall_s: float
    stage_s: dict[str, float] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    html: bool = False
    pdf: bool = False
    metrics: dict[str, Any] = field(default_factory=dict)
    tail: str = ""


def _workbench() -> list[str]:
    exe = Path(sys.executable).parent / "workbench"
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", "workbench"]


def run_seed(seed: int, runs: int, jobs: int, out: Path) -> SeedResult:
    cmd = [*_workbench(), "demo", "--seed", str(seed), "--runs", str(runs), "--out", str(out),
           "--jobs", str(jobs)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False, cwd=REPO)
    res = SeedResult(seed, proc.returncode, time.perf_counter() - t0)
    text = proc.stdout + proc.stderr
    res.tail = "\n".join(text.strip().splitlines()[-6:])
    m = re.search(r"^Stage times: (.*)$", proc.stdout, re.M)
    if m:
        for part in m.group(1).split(", "):
            name, _, value = part.rpartition(" ")[0].partition(" ")
            res.stage_s[name] = float(value)
    current = "?"  # the run of the last ingest status line (its warnings follow it)
    for line in text.splitlines():
        found = re.search(r"  run=(\S+)", line)
        if found:
            current = found.group(1)
        if line.startswith("SKIPPED "):
            _, run, why = [*line.split(" ", 2), ""][:3]
            res.skipped.setdefault(run, why)
        elif line.startswith(("FAILED", "DAMAGED")):
            res.skipped.setdefault(current if found else line.split()[-1], "ingest: " + line.strip()[:160])
        elif "push detection failed" in line:
            res.skipped.setdefault(current, "ingest: " + line.strip().removeprefix("warning: ")[:160])
    meta_path = out / "model.pkl.json"
    if meta_path.is_file():
        meta = json.loads(meta_path.read_text())
        res.metrics = {k: meta.get("metrics", {}).get(k) for k in HEADLINE}
        res.metrics["n_runs"] = len(meta.get("run_ids", []))
        for run, why in (meta.get("skipped_runs") or {}).items():
            res.skipped.setdefault(run, f"fit: {why}")
    skipped_csv = out / "data" / "skipped_runs.csv"
    if skipped_csv.is_file():
        with skipped_csv.open(newline="", encoding="utf-8") as fh:
            for row in csv.DictReader(fh):
                res.skipped.setdefault(row["run_id"], f"{row['stage']}: {row['reason']}")
    res.html = (out / "report.html").is_file()
    res.pdf = (out / "report.pdf").is_file()
    return res


def _fmt(v: Any) -> str:
    return f"{v:.3g}" if isinstance(v, float) else ("-" if v is None else str(v))


def print_block(r: SeedResult) -> None:
    print(f"== seed {r.seed}: exit {r.status}, {r.wall_s:.0f} s wall", flush=True)
    print("   stages: " + (", ".join(f"{k} {v:.1f} s" for k, v in r.stage_s.items()) or "(none printed)"))
    print(f"   report.html {'yes' if r.html else 'NO'}, report.pdf {'yes' if r.pdf else 'NO'}")
    print("   model: " + (", ".join(f"{k} {_fmt(v)}" for k, v in r.metrics.items()) or "(no model file)"))
    if r.skipped:
        print(f"   skipped runs ({len(r.skipped)}):")
        for run, why in sorted(r.skipped.items()):
            print(f"     {run}: {why}")
    else:
        print("   skipped runs: none")
    if r.status != 0 or not (r.html and r.pdf):
        print("   last lines:\n     " + r.tail.replace("\n", "\n     "))


def print_table(results: list[SeedResult]) -> None:
    head = ["seed", "exit", "wall_s", *[f"{s}_s" for s in ("simulate", "ingest", "label", "fit", "report")],
            "skipped", "html", "pdf", "n_runs", *HEADLINE]
    rows = [[str(r.seed), str(r.status), f"{r.wall_s:.0f}",
             *[_fmt(r.stage_s.get(s)) for s in ("simulate", "ingest", "label", "fit", "report")],
             str(len(r.skipped)), "yes" if r.html else "NO", "yes" if r.pdf else "NO",
             _fmt(r.metrics.get("n_runs")), *[_fmt(r.metrics.get(k)) for k in HEADLINE]] for r in results]
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(head)]
    print("  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True)))
    for row in rows:
        print("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--runs", type=int, default=90)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None, help="Folder for the seeds' demos (kept).")
    ap.add_argument("--keep", action="store_true", help="Keep the temporary folder.")
    args = ap.parse_args()
    base = args.out or Path(tempfile.mkdtemp(prefix="bench-demo-seeds-"))
    print(f"demo of {args.runs} runs, --jobs {args.jobs}, seeds {args.seeds}, in {base}; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs", flush=True)
    results = []
    try:
        for seed in args.seeds:
            r = run_seed(seed, args.runs, args.jobs, base / f"seed{seed}")
            print_block(r)
            results.append(r)
    finally:
        if args.out is None and not args.keep:
            shutil.rmtree(base, ignore_errors=True)
    print()
    print_table(results)
    print(f"load average at the end {os.getloadavg()[0]:.1f}")
    return 0 if all(r.html and r.pdf for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
