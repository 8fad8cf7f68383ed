"""A label-writing process for the load test: ``label_worker.py STORE K N RUN_ID...``.

Like a parallel job, it opens the store's labelling desk once and writes N notes ``p<K>-<i>``, one
validated transaction each, cycling over the runs; then prints ``done``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from workbench.app.label import open_desk


def main() -> None:
    store, k, n, *runs = sys.argv[1:]
    desk = open_desk(Path(store))
    for i in range(int(n)):
        change = desk.change(runs[i % len(runs)], "note", f"p{k}-{i}")
        result = desk.write([change], author=f"proc{k}", source="load test")
        assert len(result.events) == 1, result
    print("done", flush=True)


if __name__ == "__main__":
    main()
