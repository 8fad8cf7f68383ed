"""``workbench label from-names`` with a pattern that matches no run's name is an error (exit 2) saying how
many runs were looked at and what names the pattern expects; nothing is written."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from factories import make_clouds, make_wrenches, write_bag

from workbench.app.config import IngestConfig
from workbench.app.ingest import ingest
from workbench.store import Store


def test_a_pattern_that_matches_no_run_name_exits_2_with_the_count_and_the_names_expected(
        tmp_path: Path) -> None:
    bags = tmp_path / "bags"
    bags.mkdir()
    for seed, name in enumerate(("2024-05-01_a.bag", "2024-05-02_b.bag")):
        write_bag(bags / name, "ros1", make_clouds(1, 10, seed=seed), make_wrenches(5, seed=seed))
    store = tmp_path / "store"
    assert {r.status for r in ingest([bags], store, IngestConfig())} == {"ingested"}
    res = subprocess.run([sys.executable, "-m", "workbench", "label", "from-names", "--pattern",
                          "{terrain}_{rock}_run{n}", "--store", str(store)], capture_output=True, text=True,
                         check=False, timeout=120)
    assert res.returncode == 2
    assert res.stdout == ""
    [line] = res.stderr.splitlines()
    assert line == ("workbench: error: no run name matches the pattern '{terrain}_{rock}_run{n}': looked at "
                    "2 run(s) ('2024-05-01_a.bag', '2024-05-02_b.bag'); it expects names like "
                    "'flat_rock1_run1', the pattern starting at a word; nothing was written")
    assert Store.open(store, readonly=True).labels.history() == []
