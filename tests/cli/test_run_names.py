"""Every command that takes runs names them the same way (issue 15): by full id, unique id prefix, bag
name with or without its suffix, or a path to the bag; an ambiguous or unknown name is a one-line usage
error (exit 2). Runs as ``python -m workbench`` subprocesses on tiny stores."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from factories import make_clouds, make_wrenches, write_bag

from workbench.store import Store

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "analysis"))


@dataclass(frozen=True)
class Named:
    """Three ingested factory bags; two share the name flat_rock1_run001.bag (in day1/ and day2/)."""

    base: Path
    store: Path
    ids: dict[str, str]  # "day1", "day2", "uphill" -> run id


@pytest.fixture(scope="module")
def named(tmp_path_factory: pytest.TempPathFactory) -> Named:
    from workbench.app.config import IngestConfig
    from workbench.app.ingest import ingest

    base = tmp_path_factory.mktemp("run-names")
    bags = base / "bags"
    paths = {"day1": bags / "day1" / "flat_rock1_run001.bag", "day2": bags / "day2" / "flat_rock1_run001.bag",
             "uphill": bags / "uphill_rock2_run002.mcap"}
    for i, (key, path) in enumerate(paths.items()):
        path.parent.mkdir(parents=True, exist_ok=True)
        write_bag(path, "mcap-ros2" if key == "uphill" else "ros1", make_clouds(1, 60, seed=i),
                  make_wrenches(20, seed=i))
    results = ingest([bags], base / "store", IngestConfig())
    by_path = {Path(str(r.path)).resolve(): r.run_id for r in results}
    return Named(base, base / "store", {key: str(by_path[path.resolve()]) for key, path in paths.items()})


@dataclass(frozen=True)
class Modelled:
    """A store of four synthetic runs (ids run0000..run0003, bags /data/sim_flat_rock<i>_run<i>.bag) and
    a model fitted on them."""

    base: Path
    store: Path
    model: Path
    ids: list[str]


@pytest.fixture(scope="module")
def modelled(tmp_path_factory: pytest.TempPathFactory) -> Modelled:
    from pushdata import linear_campaign, store_campaign

    from workbench.analysis import FitConfig
    from workbench.app.model import ModelSetup, fit_model

    base = tmp_path_factory.mktemp("run-names-model")
    campaign = linear_campaign(4, 2, seed=5, noise_n=0.5)
    _store, ids = store_campaign(base / "store", campaign,
                                 names=[f"sim_flat_rock{i}_run{i:03d}" for i in range(4)])
    fit_model(base / "store", ModelSetup(model=FitConfig(cv_folds=0)), base / "model.pkl")
    return Modelled(base, base / "store", base / "model.pkl", ids)


def run(named: Named, *args: str | Path) -> subprocess.CompletedProcess[str]:
    """``python -m workbench ARGS`` in the fixture's folder (relative bag paths start there)."""
    return subprocess.run([sys.executable, "-m", "workbench", *map(str, args)], capture_output=True,
                          text=True, check=False, timeout=300, cwd=named.base)


def ways(named: Named) -> dict[str, str]:
    """Every way of naming the uphill run."""
    uphill = named.ids["uphill"]
    return {"id": uphill, "prefix": uphill[:6], "name": "uphill_rock2_run002.mcap",
            "stem": "uphill_rock2_run002", "path": str(named.base / "bags" / "uphill_rock2_run002.mcap"),
            "relative path": "bags/uphill_rock2_run002.mcap"}


def test_runs_lists_a_short_id_and_the_bag_name_and_query_can_select_the_name(named: Named) -> None:
    table = run(named, "runs", "--store", named.store)
    assert table.returncode == 0, table.stderr
    header, _rule, *lines = table.stdout.splitlines()
    assert header.split()[:3] == ["id", "name", "source_path"]
    listed = {line.split()[0]: line.split()[1] for line in lines[:-1]}
    assert listed == {named.ids["day1"][:12]: "flat_rock1_run001.bag", named.ids["day2"][:12]:
                      "flat_rock1_run001.bag", named.ids["uphill"][:12]: "uphill_rock2_run002.mcap"}
    as_json = json.loads(run(named, "runs", "--store", named.store, "--json").stdout)
    assert {r["run_id"] for r in as_json} == set(named.ids.values())  # machines get the full ids
    sql = "SELECT n.name, r.n_frames FROM runs r JOIN run_names n USING (run_id) ORDER BY n.name, r.run_id"
    queried = run(named, "query", sql, "--store", named.store, "--format", "csv")
    assert queried.stdout.splitlines()[1:] == ["flat_rock1_run001.bag,1", "flat_rock1_run001.bag,1",
                                               "uphill_rock2_run002.mcap,1"]


@pytest.mark.parametrize("way", ["id", "prefix", "name", "stem", "path", "relative path"])
def test_export_writes_the_rows_of_the_run_named_any_way(named: Named, way: str) -> None:
    out = named.base / f"export-{way.replace(' ', '-')}.json"
    res = run(named, "export", "wrench", "--runs", ways(named)[way], "--store", named.store, "--out", out,
              "--format", "json")
    assert res.returncode == 0, res.stderr
    rows = json.loads(out.read_text())
    assert len(rows) == 20
    assert {r["run_id"] for r in rows} == {named.ids["uphill"]}


def test_features_takes_runs_by_every_name_and_does_each_run_once(named: Named) -> None:
    names = ",".join(ways(named).values())
    res = run(named, "features", "--store", named.store, "--runs", names, "--runs",
              "./bags/day2/flat_rock1_run001.bag")
    assert res.returncode == 0, res.stderr
    lines = [line.split()[:2] for line in res.stdout.splitlines()[1:]]
    assert [run_id for _status, run_id in lines] == [named.ids["uphill"], named.ids["day2"]]
    assert {status for status, _run_id in lines} <= {"computed", "exists"}


def test_replay_takes_runs_by_name_and_path(named: Named) -> None:
    res = run(named, "replay", "uphill_rock2_run002", "bags/day1/flat_rock1_run001.bag", "--store",
              named.store, "--json")
    assert "Traceback" not in res.stderr
    outcomes = [json.loads(line) for line in res.stdout.splitlines() if line.startswith("{")]
    assert [o["run_id"] for o in outcomes] == [named.ids["uphill"], named.ids["day1"]]
    assert "no run" not in res.stdout + res.stderr  # found (the factory bags have no rock to replay)


def test_label_set_show_and_history_take_runs_by_path_prefix_and_stem(named: Named, tmp_path: Path) -> None:
    import shutil

    store = Path(shutil.copytree(named.store, tmp_path / "store"))
    res = run(named, "label", "set", "bags/day2/flat_rock1_run001.bag", "--terrain", "flat", "--store", store)
    assert res.returncode == 0, res.stderr
    shown = json.loads(run(named, "label", "show", named.ids["day2"][:8], "--store", store, "--json").stdout)
    assert (shown["run_id"], shown["terrain"]) == (named.ids["day2"], "flat")
    assert shown["name"] == "flat_rock1_run001.bag"
    path = named.base / "bags" / "day2" / "flat_rock1_run001.bag"
    history = run(named, "label", "history", path, "--store", store, "--json")
    assert [e["run_id"] for e in json.loads(history.stdout)] == [named.ids["day2"]]


def _predict(modelled: Modelled, *names: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "workbench", "predict", "--runs", ",".join(names), "--store",
                           str(modelled.store), "--model", str(modelled.model), "--json"],
                          capture_output=True, text=True, check=False, timeout=300, cwd=modelled.base)


def test_predict_takes_runs_by_bag_name_stem_id_and_path(modelled: Modelled) -> None:
    res = _predict(modelled, "sim_flat_rock1_run001.bag", "sim_flat_rock2_run002", "run0003",
                   "/data/sim_flat_rock0_run000.bag")
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["run_ids"] == ["run0001", "run0002", "run0003", "run0000"]
    assert {p["run_id"] for p in doc["predictions"]} == set(modelled.ids)


def _command(named: Named, command: str, name: str) -> list[str | Path]:
    out = named.base / "never-written.json"
    return {
        "export": ["export", "wrench", "--runs", name, "--out", out, "--store", named.store],
        "features": ["features", "--runs", name, "--store", named.store],
        "replay": ["replay", name, "--store", named.store],
        "label set": ["label", "set", name, "--terrain", "flat", "--store", named.store],
        "label show": ["label", "show", name, "--store", named.store],
    }[command]


COMMANDS = ["export", "features", "replay", "label set", "label show"]


def _one_line_usage_error(res: subprocess.CompletedProcess[str]) -> str:
    assert res.returncode == 2, res.stdout + res.stderr
    assert "Traceback" not in res.stderr
    assert res.stderr.count("\n") == 1, res.stderr
    assert res.stderr.startswith("workbench: error: ")
    return res.stderr


@pytest.mark.parametrize("command", COMMANDS)
def test_a_bag_name_two_runs_share_is_a_one_line_usage_error_listing_both(named: Named, command: str) -> None:
    err = _one_line_usage_error(run(named, *_command(named, command, "flat_rock1_run001")))
    assert "'flat_rock1_run001' matches 2 runs: " in err
    for day in ("day1", "day2"):
        assert f"{named.ids[day][:12]} ({day}/flat_rock1_run001.bag)" in err
    assert not (named.base / "never-written.json").exists()


@pytest.mark.parametrize("command", COMMANDS)
def test_an_unknown_name_is_a_one_line_usage_error_naming_workbench_runs(named: Named, command: str) -> None:
    err = _one_line_usage_error(run(named, *_command(named, command, "no_such_bag")))
    assert "no run 'no_such_bag' in the store at " in err
    assert "'workbench runs'" in err


def _commit_run(store: Store, run_id: str, source_path: str) -> None:
    with store.begin_run(run_id) as w:
        w.append("runs", {
            "source_path": [source_path], "format": ["mcap"], "storage": [None], "compression": [None],
            "size_bytes": [1], "start_ns": [None], "end_ns": [None], "duration_s": [None],
            "n_messages_announced": [None], "n_messages_read": [0], "n_frames": [0], "n_wrench": [0],
            "health": ["ok"], "warnings": [[]], "ingested_at_ns": [0], "workbench_version": ["test"],
            "config_json": ["{}"], "features_config_hash": [None]})
        w.commit()


def test_an_id_prefix_several_runs_share_is_a_one_line_usage_error(tmp_path: Path) -> None:
    store = Store.open(tmp_path / "store", create=True)
    for i in range(4):
        _commit_run(store, f"run{i:04d}", f"/data/sim_flat_rock{i}_run{i:03d}.bag")
    res = subprocess.run([sys.executable, "-m", "workbench", "export", "runs", "--runs", "run0", "--out",
                          str(tmp_path / "x.json"), "--store", str(store.root)], capture_output=True,
                         text=True, check=False, timeout=300)
    err = _one_line_usage_error(res)
    assert "'run0' matches 4 runs: run0000 (sim_flat_rock0_run000.bag), run0001" in err
    assert not (tmp_path / "x.json").exists()


def test_predict_refuses_an_ambiguous_prefix_in_one_line(modelled: Modelled) -> None:
    assert "'run0' matches 4 runs" in _one_line_usage_error(_predict(modelled, "run0"))
