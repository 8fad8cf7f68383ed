"""A separate process that writes wrench rows into a store, for the atomicity and concurrency tests.

Run as ``python store_worker.py ROOT RUN_ID [options]``. It prints one line per event and flushes:
``begun``, ``appended <i>``, ``paused`` (then waits for a line on stdin), ``committed``,
``skipped`` (the run was already committed). Batch ``i`` holds ``rows`` rows with ``fx = value``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from workbench.store import Store


def wrench_batch(i: int, rows: int, value: float) -> dict[str, object]:
    stamp = np.arange(i * rows, (i + 1) * rows, dtype=np.int64) * 1_000_000 + 1_700_000_000_000_000_000
    return {
        "stamp_ns": stamp, "log_time_ns": stamp + 7, "topic": "/ft", "frame_id": "ft_link",
        "fx": np.full(rows, value), "fy": np.sin(stamp % 1000 / 100.0), "fz": np.zeros(rows),
        "tx": np.ones(rows), "ty": np.full(rows, -value), "tz": np.linspace(0.0, 1.0, rows),
    }


def write(store: Store, args: argparse.Namespace, value: float) -> str:
    with store.begin_run(args.run_id, force=args.force) as writer:
        if writer.already_committed:
            return "skipped"
        print("begun", flush=True)
        for i in range(args.batches):
            writer.append("wrench", wrench_batch(i, args.rows, value))
            print(f"appended {i}", flush=True)
            if args.pause_after is not None and i + 1 == args.pause_after:
                print("paused", flush=True)
                sys.stdin.readline()
        writer.set_provenance(value=value)
        writer.commit()
    return "committed"


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("root", type=Path)
    parser.add_argument("run_id")
    parser.add_argument("--batches", type=int, default=3)
    parser.add_argument("--rows", type=int, default=100)
    parser.add_argument("--value", type=float, default=1.0)
    parser.add_argument("--force", action="store_true")
    parser.add_argument("--pause-after", type=int, default=None)
    parser.add_argument("--repeat", type=int, default=1, help="commit this many times, value + k each")
    args = parser.parse_args()
    store = Store.open(args.root, create=True)
    for k in range(args.repeat):
        print(write(store, args, args.value + k), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
