"""The ingest use case without features starts lean (issue 18): a fresh interpreter that imports
:mod:`workbench.app.intake` and ingests a one-frame MCAP bag with ``features=False`` imports none of
the modules only other formats, other commands or a later first use need.

Structural, not timed (``tests/cli/test_startup.py`` checks the same through the CLI; the seconds are
in the issue note)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from factories import make_clouds, make_wrenches, write_bag

NOT_IMPORTED = (
    "importlib.metadata", "email",  # package versions come from the dist-info directories
    "multiprocessing", "concurrent.futures.process",  # one bag, one process: no pool
    "tomllib",  # no config file given
    "numpy.ma",  # 20 ms on first use: the store wraps plain numpy columns without pa.array
    "workbench.io.ros1", "workbench.io.db3", "workbench.io.metadata",  # other formats' readers
    # the store's parts an ingest does not use: labels, models, evaluations, checks, queries, CSV export
    "workbench.store.labels", "workbench.store.models", "workbench.store.evaluations",
    "workbench.store.check", "workbench.store.views", "workbench.store.runs", "pyarrow.csv",
)

_RUN = """
import json, sys
from pathlib import Path
from workbench.app.intake import ingest_inputs, load_ingest_setup
batch = ingest_inputs([Path(sys.argv[1])], Path(sys.argv[2]), load_ingest_setup(None, features=False))
assert batch.outcome == "ok", batch
print(json.dumps(sorted(sys.modules)))
"""


def _imported(modules: set[str], names: tuple[str, ...]) -> list[str]:
    return sorted(m for m in modules if any(m == n or m.startswith(n + ".") for n in names))


def test_an_mcap_ingest_without_features_imports_only_what_it_reads_and_stores(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "one.mcap", "mcap-ros2", make_clouds(1, 500), make_wrenches(50))
    proc = subprocess.run([sys.executable, "-c", _RUN, str(bag), str(tmp_path / "store")],
                          capture_output=True, text=True, check=False, timeout=120)
    assert proc.returncode == 0, proc.stderr
    modules = set(json.loads(proc.stdout.strip().splitlines()[-1]))
    assert "workbench.store" in modules  # the ingest ran through
    assert _imported(modules, NOT_IMPORTED) == []
