"""Benchmark: one run's features in one task against frame batches side by side (``--frames-per-task``).

Writes a bag of ``--frames`` 100k-point clouds (512) of ``--scene``: ``rocks`` (default; the synthetic
rock scenes of ``bench_features.py``: sloped ground, one study rock, stereo-like depth noise, about
6 ms of perception per frame) or ``noise`` (the realistic-size bag of ``bench_ingest.py``, Gaussian
points with no ground, which perception finds far costlier per frame), ingests it once with
``--no-features``, then times the whole command ``workbench features --force`` on that run,
alternating:

* one task: ``--jobs 1`` (the run's frames perceived one after the other in one process);
* batches: ``--jobs 2 --frames-per-task N`` (one task per batch of about N frames, two worker
  processes; each task reads only the chunks that hold its frames; this process merges and commits).

Prints the median wall time of ``--repeat`` runs (3), frames per second and the batches/one-task
ratio, and checks once that both give the same obstacles and target points. Usage:
``python bench/bench_feature_batches.py [--scene rocks] [--frames 512] [--frames-per-task 128] [--repeat 3]
[--keep DIR]``.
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

import bench_features
import bench_ingest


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
    parser.add_argument("--scene", choices=("rocks", "noise"), default="rocks")
    parser.add_argument("--frames", type=int, default=512)
    parser.add_argument("--frames-per-task", type=int, default=128)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--keep", type=Path, default=None, help="folder to write the bag and stores in")
    args = parser.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="bench-batches-"))
    work.mkdir(parents=True, exist_ok=True)
    bag = work / f"{args.scene}-{args.frames}.mcap"
    if not bag.exists():
        if args.scene == "rocks":
            bench_features.write_bag(bag, bench_features.make_frames(16, 100_000), args.frames)
        else:  # clouds at 10 Hz: 10 frames a second of bag, about 1.5 MB each
            bench_ingest.write_bag(bag, args.frames * 1.5)
        print(f"wrote {bag} ({bag.stat().st_size / 1e6:.0f} MB)")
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
