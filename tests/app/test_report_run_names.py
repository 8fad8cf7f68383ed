"""The report names runs like every command (ids, prefixes, bag names, paths) and has each run's bag
name for its force-trace and replay panels (issue 15)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "report"))

from knownstore import make_known_store

from workbench.app import reportdata as data
from workbench.core import UsageError
from workbench.report import replay_section, run_trace, traces_section
from workbench.store import Store


@pytest.fixture
def known(tmp_path: Path) -> Store:
    return Store.open(make_known_store(tmp_path / "known"), readonly=True)


def test_the_report_selects_runs_by_bag_name_path_or_id_and_refuses_an_unknown_one(known: Store) -> None:
    con = known.connect()
    try:
        assert data.select_runs(con, known, ["run_d.mcap", "/data/run_b.mcap", "run_a"], None) == [
            "run_a", "run_b", "run_d"]
        with pytest.raises(UsageError, match=r"no run 'run_zz' in the store at .*'workbench runs'"):
            data.select_runs(con, known, ["run_zz"], None)
        names = data.run_names(con, ["run_a", "run_c", "nope"])
        assert names == {"run_a": "run_a.mcap", "run_c": "run_c.mcap"}
    finally:
        con.close()


def test_the_trace_tables_carry_each_runs_bag_name_for_the_panel_titles() -> None:
    t = np.arange(5, dtype=np.int64) * 1_000_000_000
    traces = [run_trace(r, t, np.ones(5), [], trace_points=10) for r in ("a" * 24, "b" * 24)]
    names = {"a" * 24: "sim_flat_rock1_run001.mcap"}
    s = traces_section(["a" * 24, "b" * 24], traces, trace_points=10, max_traces=12, names=names)
    by_run = {r["run_id"]: r["name"] for r in s.table("traces").records()}
    assert by_run == {"a" * 24: "sim_flat_rock1_run001.mcap", "b" * 24: None}
    replays = [{"run_id": "a" * 24, "params_hash": "p", "status": "ok", "rmse_n": 1.0}]
    samples = {"a" * 24: [{"stamp_ns": i, "f_log_n": 1.0, "f_sim_n": 1.0} for i in range(3)]}
    r = replay_section(replays, [("a" * 24, "p")], samples, trace_points=10, max_traces=3, names=names)
    assert {row["name"] for row in r.table("replay_traces").records()} == {"sim_flat_rock1_run001.mcap"}
