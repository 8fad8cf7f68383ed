"""Benchmark: one large bag ingested whole against read by chunk-range tasks (``[ingest] split_bytes``).

Writes the realistic bag of ``bench_ingest.py`` (plain MCAP, 100k-point clouds at 10 Hz plus a 500 Hz
WrenchStamped stream, zstd chunks; ``--mb`` of it, 400 by default) into a temporary folder, then times
the whole command ``workbench ingest --no-features --force`` into a fresh store, alternating:

* whole: ``split_bytes = 0`` (one task reads the bag);
* split: ``split_bytes = --split-mb`` (one task per chunk range, merged into one run),

each with ``--jobs 1`` and ``--jobs 2``. Prints the median wall time of ``--repeat`` runs (3), the
throughput in MB/s and the split/whole ratio per job count, and checks once that both stores hold the
same tables. Usage: ``python bench/bench_split.py [--mb 400] [--split-mb 64] [--repeat 3] [--keep DIR]``.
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


def ingest_command(bag: Path, store: Path, config: Path, jobs: int) -> float:
    """Wall time of one ``workbench ingest`` command (a fresh process, start-up included)."""
    shutil.rmtree(store, ignore_errors=True)
    cmd = [sys.executable, "-m", "workbench", "ingest", str(bag), "--store", str(store),
           "--config", str(config), "--jobs", str(jobs), "--no-features", "--force"]
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t


def same_tables(a: Path, b: Path) -> bool:
    """Whether two stores hold the same run tables (``runs.ingested_at_ns`` aside)."""
    from workbench.store import Store, tables_in_scope

    left, right = Store.open(a), Store.open(b)
    for schema in tables_in_scope("run"):
        drop = ["ingested_at_ns"] if schema.name == "runs" else []
        if not left.table(schema.name).drop_columns(drop).equals(right.table(schema.name).drop_columns(drop)):
            return False
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mb", type=float, default=400.0)
    parser.add_argument("--split-mb", type=float, default=64.0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--keep", type=Path, default=None, help="folder to write the bag and stores in")
    args = parser.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="bench-split-"))
    work.mkdir(parents=True, exist_ok=True)
    bag = work / "large.mcap"
    if not bag.exists():
        counts = write_bag(bag, args.mb)
        print(f"wrote {bag} ({bag.stat().st_size / 1e6:.0f} MB, {counts['clouds']} clouds, "
              f"{counts['wrench']} wrench samples)")
    size_mb = bag.stat().st_size / 1e6
    configs = {}
    for name, split in (("whole", 0), ("split", int(args.split_mb * 2**20))):
        configs[name] = work / f"{name}.toml"
        configs[name].write_text(f"[ingest]\nsplit_bytes = {split}\n")
    from workbench.io import open_bag

    with open_bag(bag) as reader:
        n_ranges = len(reader.chunk_ranges(int(args.split_mb * 2**20)))
    print(f"bag {size_mb:.0f} MB; split_bytes {args.split_mb:g} MiB -> {n_ranges} chunk ranges")
    with bag.open("rb") as fh:  # into the page cache
        while fh.read(16 << 20):
            pass
    times: dict[tuple[str, int], list[float]] = {}
    for _ in range(args.repeat):
        for jobs in (1, 2):
            for name in ("whole", "split"):
                times.setdefault((name, jobs), []).append(
                    ingest_command(bag, work / f"store-{name}-{jobs}", configs[name], jobs))
    print(f"{'':14}{'median s':>10}{'MB/s':>8}   runs (s)")
    for (name, jobs), got in times.items():
        med = statistics.median(got)
        print(f"{name} --jobs {jobs}  {med:10.2f}{size_mb / med:8.0f}   {', '.join(f'{t:.2f}' for t in got)}")
    for jobs in (1, 2):
        ratio = statistics.median(times[("split", jobs)]) / statistics.median(times[("whole", jobs)])
        print(f"split / whole wall time at --jobs {jobs}: {ratio:.2f}")
    print("tables identical (--jobs 2):", same_tables(work / "store-whole-2", work / "store-split-2"))
    if args.keep is None:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
