"""Benchmark: one run's features in one task against frame batches side by side (``--frames-per-task``).

Writes the realistic bag of ``bench_ingest.py`` (plain MCAP, 100k-point clouds at 10 Hz plus a 500 Hz
WrenchStamped stream, zstd chunks; ``--mb`` of it, 150 by default), ingests it once with
``--no-features``, then times the whole command ``workbench features --force`` on that run,
alternating:

* one task: ``--jobs 1`` (the run's frames perceived one after the other in one process);
* batches: ``--jobs 2 --frames-per-task N`` (one task per batch of about N frames, two worker
  processes; each task reads only the chunks that hold its frames; this process merges and commits).

Prints the median wall time of ``--repeat`` runs (3), frames per second and the batches/one-task
ratio, and checks once that both give the same obstacles and target points. Usage:
``python bench/bench_feature_batches.py [--mb 150] [--frames-per-task 32] [--repeat 3] [--keep DIR]``.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_ingest import write_bag


def workbench(*args: str) -> float:
    """Wall time of one ``workbench`` command (a fresh process, start-up included)."""
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "workbench", *args], check=True, capture_output=True)
    return time.perf_counter() - t


def feature_tables(store: Path) -> tuple[object, object]:
    from workbench.app.perception import PerceptionConfig
    from workbench.store import Store

    s, key = Store.open(store), PerceptionConfig().key
    return s.table("obstacles", scope_key=key), s.table("target_points", scope_key=key)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mb", type=float, default=150.0)
    parser.add_argument("--frames-per-task", type=int, default=32)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--keep", type=Path, default=None, help="folder to write the bag and stores in")
    args = parser.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="bench-batches-"))
    work.mkdir(parents=True, exist_ok=True)
    bag = work / "run.mcap"
    if not bag.exists():
        counts = write_bag(bag, args.mb)
        print(f"wrote {bag} ({bag.stat().st_size / 1e6:.0f} MB, {counts['clouds']} clouds)")
    stores = {name: work / f"store-{name}" for name in ("one", "batches")}
    for store in stores.values():
        shutil.rmtree(store, ignore_errors=True)
        workbench("ingest", str(bag), "--store", str(store), "--no-features")
    from workbench.store import Store

    [row] = Store.open(stores["one"]).query("SELECT n_frames FROM runs").to_pylist()
    n_frames = int(row["n_frames"])
    n_batches = -(-n_frames // args.frames_per_task)
    print(f"bag {bag.stat().st_size / 1e6:.0f} MB, {n_frames} frames; --frames-per-task "
          f"{args.frames_per_task} -> {n_batches} batches")
    runs = {"one": ["--jobs", "1"],
            "batches": ["--jobs", "2", "--frames-per-task", str(args.frames_per_task)]}
    times: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(args.repeat):
        for name, extra in runs.items():
            times[name].append(workbench("features", "--store", str(stores[name]), "--force", *extra))
    a, b = feature_tables(stores["one"]), feature_tables(stores["batches"])
    same = all(x.equals(y) for x, y in zip(a, b, strict=True))  # type: ignore[attr-defined]
    med = {name: statistics.median(t) for name, t in times.items()}
    for name in runs:
        print(f"{name:8s} median {med[name]:6.2f} s  {n_frames / med[name]:6.1f} frames/s  "
              f"(runs: {', '.join(f'{t:.2f}' for t in times[name])})")
    print(f"batches / one task: {med['batches'] / med['one']:.2f} of the time "
          f"({med['one'] / med['batches']:.2f}x); same obstacles and target points: {same}")


if __name__ == "__main__":
    main()
