"""Benchmark: ingest on this machine against ingest on a Dask LocalCluster, and what a task costs.

Simulates a small campaign (ROS 2 MCAP pushes, ``--bags`` of them), then measures in one run,
alternating the contenders, each ``--repeat`` times:

* the whole ``workbench ingest`` command (features and push events included) into a fresh store:
  local ``--jobs 1``, local ``--jobs 2`` and ``--cluster local:2`` (MB/s of bags, runs/s);
* the fixed cost of a cluster command: starting a LocalCluster of two workers and checking that they
  see the store (``open_client`` + ``check_shared``), in this process;
* the per-task overhead: the same ingest in this process, with ``jobs=2`` (a process pool) and on a
  warm LocalCluster of two (started once, its workers' imports warmed by a first ingest, reached by
  its ``tcp://`` address as a long-lived cluster would be), per task (cluster minus local), and the
  median of each bag's own ingest time (``IngestResult.seconds``, measured inside the task);
* the dispatch round trip of an empty task (one at a time): LocalCluster against a process pool;
* the store write rate: bytes committed per run and per second of task time;
* then, from :mod:`bench_startup` (skipped with ``--startup-mb 0``): the fixed start-up of
  ``workbench ingest --no-features`` and the whole command's throughput over the ``mcap`` library's
  raw iteration on the realistic bag (100k-point clouds at 10 Hz plus a 500 Hz wrench, ROS 2 MCAP,
  ``--startup-mb`` MB, written into ``--keep`` or a temporary folder);
* a summary of issue 18's numbers against their targets.

Usage: ``python bench/bench_cluster.py [--bags 6] [--repeat 3] [--startup-mb 1200] [--keep DIR]``.
Medians are printed; the machine's load (``os.getloadavg``) is printed too, since it moves every
number.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

BIN = Path(sys.executable).parent


def _size(path: Path) -> int:
    if not path.is_dir():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def _noop(x: int) -> int:
    return x


def _command(bags: Path, store: Path, extra: list[str]) -> float:
    shutil.rmtree(store, ignore_errors=True)
    t0 = time.perf_counter()
    done = subprocess.run([str(BIN / "workbench"), "ingest", str(bags), "--store", str(store), *extra],
                          capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"ingest {' '.join(extra)} failed ({done.returncode}): {done.stderr}")
    return wall


def _in_process(bags: Path, store: Path, jobs: int, cluster: str | None) -> tuple[float, list[float]]:
    from workbench.app.intake import ingest_inputs, load_ingest_setup

    shutil.rmtree(store, ignore_errors=True)
    t0 = time.perf_counter()
    batch = ingest_inputs([bags], store, load_ingest_setup(None), jobs=jobs, cluster=cluster)
    return time.perf_counter() - t0, [r.seconds for r in batch.results]


def _cluster_fixed(store: Path) -> float:
    from workbench.app.cluster import check_shared, open_client
    from workbench.store import Store

    Store.open(store, create=True)
    t0 = time.perf_counter()
    with open_client("local:2") as client:
        check_shared(client, store)
        return time.perf_counter() - t0


def _round_trips(n: int) -> tuple[float, float]:
    """Median seconds of one empty task, submitted and awaited one at a time: LocalCluster, pool."""
    from workbench.app.cluster import open_client

    with open_client("local:2") as client:
        client.submit(_noop, -1, pure=False).result()  # warm
        dask_s = []
        for i in range(n):
            t0 = time.perf_counter()
            client.submit(_noop, i, pure=False).result()
            dask_s.append(time.perf_counter() - t0)
    with ProcessPoolExecutor(2) as pool:
        pool.submit(_noop, -1).result()
        pool_s = []
        for i in range(n):
            t0 = time.perf_counter()
            pool.submit(_noop, i).result()
            pool_s.append(time.perf_counter() - t0)
    return statistics.median(dask_s), statistics.median(pool_s)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bags", type=int, default=6)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--startup-mb", type=float, default=1200.0,
                        help="size of bench_startup's realistic bag (0: skip the start-up part)")
    parser.add_argument("--keep", type=Path, default=None,
                        help="reuse/keep the campaign and bags in this folder")
    args = parser.parse_args()

    from workbench.app.simulate import simulate
    from workbench.sim import SimConfig

    work = Path(tempfile.mkdtemp(prefix="bench-cluster-"))
    try:
        bags = args.keep / "bags" if args.keep else work / "bags"
        simulate(args.bags, bags, "ros2-mcap", 3, SimConfig(), 2)
        files = [p for p in bags.iterdir() if p.name.startswith("sim_") and not p.name.endswith(".json")]
        mb = sum(_size(p) for p in files) / 1e6
        print(f"campaign: {len(files)} bags, {mb:.1f} MB (ROS 2 MCAP, features and push events on); "
              f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")

        contenders = {"local --jobs 1": ["--jobs", "1"], "local --jobs 2": ["--jobs", "2"],
                      "--cluster local:2": ["--cluster", "local:2"]}
        walls: dict[str, list[float]] = {k: [] for k in contenders}
        fixed: list[float] = []
        pool_runs: list[tuple[float, list[float]]] = []
        dask_runs: list[tuple[float, list[float]]] = []
        store = work / "store"
        from distributed import LocalCluster

        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                          scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}) as warm:
            address = warm.scheduler_address
            _in_process(bags, store, 1, address)  # warm the workers' imports
            for _ in range(args.repeat):
                for name, extra in contenders.items():
                    walls[name].append(_command(bags, store, extra))
                pool_runs.append(_in_process(bags, store, 2, None))
                dask_runs.append(_in_process(bags, store, 1, address))
                shutil.rmtree(store, ignore_errors=True)
                fixed.append(_cluster_fixed(store))
                shutil.rmtree(store, ignore_errors=True)
        store_mb = _size(_last_store(bags, store)) / 1e6

        print("\nwhole command (median of", args.repeat, "):")
        base = statistics.median(walls["local --jobs 1"])
        for name, ws in walls.items():
            w = statistics.median(ws)
            print(f"  {name:18} {w:6.2f} s  {mb / w:6.1f} MB/s  {len(files) / w:5.2f} runs/s  "
                  f"speed-up {base / w:4.2f}")

        n = len(files)
        fixed_s = statistics.median(fixed)
        pool_wall = statistics.median(w for w, _ in pool_runs)
        dask_wall = statistics.median(w for w, _ in dask_runs)
        pool_task = statistics.median(s for _, ss in pool_runs for s in ss)
        dask_task = statistics.median(s for _, ss in dask_runs for s in ss)
        print(f"\ncluster fixed cost (LocalCluster of 2 + store check): {fixed_s:.2f} s")
        print(f"in-process ingest, {n} bags: process pool (jobs=2) {pool_wall:.2f} s, warm LocalCluster of 2 "
              f"{dask_wall:.2f} s")
        over = statistics.median((d - p) / n for (d, _), (p, _) in zip(dask_runs, pool_runs, strict=True))
        print(f"per-task overhead, warm cluster minus pool (median): {over * 1e3:+.0f} ms of wall per task "
              f"({over * 2e3:+.0f} ms of worker time with 2 workers)")
        print(f"per-bag ingest time inside the task (median): pool {pool_task * 1e3:.0f} ms, "
              f"warm cluster {dask_task * 1e3:.0f} ms, difference {(dask_task - pool_task) * 1e3:+.0f} ms")
        dask_rt, pool_rt = _round_trips(50)
        print(f"empty-task round trip (median of 50): LocalCluster {dask_rt * 1e3:.2f} ms, "
              f"process pool {pool_rt * 1e3:.2f} ms")
        cluster_wall = statistics.median(walls["--cluster local:2"])
        print(f"store write: {store_mb / n:.2f} MB per run; at --cluster local:2 "
              f"{store_mb / cluster_wall:.1f} MB/s into the store ({store_mb / (dask_task * n):.1f} MB per "
              "task-second)")
        if args.startup_mb > 0:
            import bench_startup

            print(f"\nstart-up and raw-iteration ratio (bench_startup, {args.startup_mb:.0f} MB bag, "
                  f"median of {max(args.repeat, 5)}; load average {os.getloadavg()[0]:.1f}):")
            r = bench_startup.measure(args.keep / "startup" if args.keep else work / "startup",
                                      args.startup_mb, max(args.repeat, 5))
            bench_startup.show(r)
            print("\nissue 18 summary (medians):")
            for name, ws in walls.items():
                print(f"  {name:18} {mb / statistics.median(ws):6.1f} MB/s")
            print(f"  per-task overhead  {over * 1e3:+.0f} ms (warm cluster minus process pool), empty-task "
                  f"round trip {dask_rt * 1e3:.1f} ms vs {pool_rt * 1e3:.2f} ms")
            print(f"  fixed start-up     {r['fixed_startup_s']:.3f} s of `ingest --no-features` "
                  "(target <= 0.4)")
            print(f"  whole command      {r['ingest_command_over_mcap_iterate']:.2f} of mcap raw iteration "
                  "(target >= 0.6)")
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _last_store(bags: Path, store: Path) -> Path:
    """A fresh store of the campaign (local --jobs 2), to weigh what the runs write."""
    _command(bags, store, ["--jobs", "2"])
    return store


if __name__ == "__main__":
    main()
