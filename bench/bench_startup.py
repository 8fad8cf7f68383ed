"""Benchmark of issue 18's single-machine overhead: fixed start-up and whole-command throughput.

Prints, in one run (medians of ``--repeat`` rounds, the contenders alternating within each round):

* ``python -c pass`` (the interpreter alone) and ``workbench --help``;
* ``workbench ingest --no-features`` of a one-frame bag (one 100k-point cloud and 50 wrench
  samples, 1.6 MB): the whole command, the in-process work of the same ingest in a warm process
  (imports done, one ingest before), and the difference, the command's fixed start-up
  (target <= 0.4 s);
* the summed top-level ``-X importtime`` of that command (what the imports alone cost);
* ``workbench ingest --no-features`` of a realistic ROS 2 MCAP bag (100k-point clouds at 10 Hz plus
  a 500 Hz wrench stream, written with the mcap writer and rosbags' CDR serialiser as in
  ``bench_ingest.py``, ``--mb`` MB, in /tmp) against the ``mcap`` library's raw iteration of every
  message of the same file (``make_reader(...).iter_messages()``), as MB/s and their ratio
  (target >= 0.6). Both read from the page cache (one raw read first).

The package's modules are byte-compiled first, as ``scripts/setup.sh`` leaves them. Each command is a
fresh subprocess (``python -m workbench``); the CPU seconds (user + sys) of the
small commands are printed next to their wall times, as they are steadier on a loaded machine.

Usage: ``python bench/bench_startup.py [--mb 600] [--repeat 5] [--keep DIR]``.
"""

from __future__ import annotations

import argparse
import json
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_ingest import CLOUD_HZ, N_POINTS, mcap_iterate, raw_read, write_bag

_WARM_INGEST = """
import shutil, sys, time
from pathlib import Path
from workbench.app.intake import ingest_inputs, load_ingest_setup
bag, a, b = map(Path, sys.argv[1:4])
setup = load_ingest_setup(None, features=False)
ingest_inputs([bag], a, setup)  # imports, first-use code generation
t0 = time.perf_counter()
ingest_inputs([bag], b, setup)
print(time.perf_counter() - t0)
"""


def _child_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _timed(cmd: list[str], before: Callable[[], None] | None = None) -> tuple[float, float, str]:
    """(wall s, CPU s, stdout) of one subprocess."""
    if before is not None:
        before()
    cpu0, t0 = _child_cpu(), time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False, cwd=tempfile.gettempdir())
    wall, cpu = time.perf_counter() - t0, _child_cpu() - cpu0
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr[-3000:])
        raise SystemExit(f"{' '.join(cmd)} exited {proc.returncode}")
    return wall, cpu, proc.stdout + proc.stderr


def _workbench(*args: str) -> list[str]:
    return [sys.executable, "-m", "workbench", *args]


def import_seconds(bag: Path, store: Path) -> tuple[float, list[tuple[str, float]]]:
    """Summed top-level ``-X importtime`` of a one-frame ingest, and its five largest imports."""
    shutil.rmtree(store, ignore_errors=True)
    _, _, out = _timed([sys.executable, "-X", "importtime", "-m", "workbench", "ingest", str(bag),
                        "--store", str(store), "--no-features"])
    top = [(m.group(2), int(m.group(1)) / 1e6)
           for m in re.finditer(r"^import time:\s+\d+ \|\s+(\d+) \| (\S+)$", out, re.MULTILINE)]
    return sum(s for _, s in top), sorted(top, key=lambda x: -x[1])[:5]


def measure(work: Path, mb: float, repeat: int) -> dict[str, object]:
    """Every number of this bench, the bags written into (or reused from) ``work``; see :func:`show`."""
    import compileall

    import workbench

    # as scripts/setup.sh leaves it: where PYTHONDONTWRITEBYTECODE is set, a module edited since would
    # otherwise be compiled from source in every process (~0.1 s of start-up for a few dozen modules)
    compileall.compile_dir(str(Path(workbench.__file__).parent), quiet=1)
    work.mkdir(parents=True, exist_ok=True)
    one, big = work / "one-frame.mcap", work / f"realistic-{mb:.0f}.mcap"
    if not one.exists():
        write_bag(one, N_POINTS * 16 / 1e6)  # one cloud, 1e9 / CLOUD_HZ ns of wrench
    if not big.exists():
        counts = write_bag(big, mb)
        print(f"wrote {big} ({big.stat().st_size / 1e6:.0f} MB): {counts}")
    size_mb = big.stat().st_size / 1e6
    store, warm_a, warm_b = work / "store", work / "warm-a", work / "warm-b"

    def fresh() -> None:
        shutil.rmtree(store, ignore_errors=True)

    def fresh_warm() -> None:
        for d in (warm_a, warm_b):
            shutil.rmtree(d, ignore_errors=True)

    rows: dict[str, list[tuple[float, float]]] = {k: [] for k in ("pass", "help", "one", "big")}
    warm: list[float] = []
    raw_read(big)
    its = []
    for _ in range(repeat):
        rows["pass"].append(_timed([sys.executable, "-c", "pass"])[:2])
        rows["help"].append(_timed(_workbench("--help"))[:2])
        rows["one"].append(_timed(_workbench("ingest", str(one), "--store", str(store), "--no-features"),
                                  fresh)[:2])
        _, _, out = _timed([sys.executable, "-c", _WARM_INGEST, str(one), str(warm_a), str(warm_b)],
                           fresh_warm)
        warm.append(float(out.split()[-1]))
        its.append(mcap_iterate(big))
        rows["big"].append(_timed(_workbench("ingest", str(big), "--store", str(store), "--no-features"),
                                  fresh)[:2])
    med = {k: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v))
           for k, v in rows.items()}
    warm_s, it_s = statistics.median(warm), statistics.median(its)
    imports_s, top = import_seconds(one, store)
    startup = med["one"][0] - warm_s
    return {
        "repeat": repeat, "top_imports": top,
        "python_pass_s": round(med["pass"][0], 3), "python_pass_cpu_s": round(med["pass"][1], 3),
        "help_s": round(med["help"][0], 3), "help_cpu_s": round(med["help"][1], 3),
        "one_frame_ingest_s": round(med["one"][0], 3), "one_frame_ingest_cpu_s": round(med["one"][1], 3),
        "one_frame_in_process_s": round(warm_s, 3),
        "fixed_startup_s": round(startup, 3),
        "one_frame_imports_s": round(imports_s, 3),
        "bag_mb": round(size_mb, 1),
        "mcap_iterate_mb_s": round(size_mb / it_s),
        "ingest_command_mb_s": round(size_mb / med["big"][0]),
        "ingest_command_over_mcap_iterate": round(it_s / med["big"][0], 3),
    }


def show(r: dict[str, Any]) -> None:
    """Print what :func:`measure` found, then the numbers as one JSON line."""
    print(f"medians of {r['repeat']}; wall s (CPU s)")
    print(f"python -c pass           {r['python_pass_s']:6.3f} ({r['python_pass_cpu_s']:.3f})")
    print(f"workbench --help         {r['help_s']:6.3f} ({r['help_cpu_s']:.3f})   "
          f"over python {r['help_s'] / r['python_pass_s']:.1f}x")
    print(f"one-frame ingest         {r['one_frame_ingest_s']:6.3f} ({r['one_frame_ingest_cpu_s']:.3f})   "
          f"in-process work {r['one_frame_in_process_s']:.3f}   fixed start-up {r['fixed_startup_s']:.3f} "
          "(target <= 0.4)")
    print(f"  -X importtime          {r['one_frame_imports_s']:6.3f}   largest: "
          + ", ".join(f"{name} {s:.3f}" for name, s in r["top_imports"]))
    print(f"realistic bag            {r['bag_mb']:6.0f} MB ({CLOUD_HZ} Hz clouds of {N_POINTS} points, "
          "500 Hz wrench)")
    print(f"mcap raw iteration       {r['mcap_iterate_mb_s']:>6} MB/s")
    print(f"ingest --no-features     {r['ingest_command_mb_s']:>6} MB/s   ratio to mcap iteration "
          f"{r['ingest_command_over_mcap_iterate']:.2f} (target >= 0.6)")
    print(json.dumps({k: v for k, v in r.items() if k not in ("repeat", "top_imports")}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mb", type=float, default=600.0, help="size of the realistic bag in MB")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--keep", type=Path, default=None, help="folder to keep the bags in")
    args = ap.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="wb-bench-startup-"))
    show(measure(work, args.mb, args.repeat))
    if args.keep is None:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
