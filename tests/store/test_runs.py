"""Naming runs: one resolver for ids, id prefixes, bag names and paths, and the run_names view."""

from __future__ import annotations

from pathlib import Path

import pytest

from workbench.core.errors import StoreError, UsageError
from workbench.store import (
    AmbiguousRunError,
    RunName,
    RunNameError,
    RunNotFoundError,
    Store,
    bag_name,
    bag_stem,
    resolve_run,
    resolve_runs,
    short_id,
)

A = "c7f8f9a2b4d1e0f3a5b6c7d8"
B = "c7f8aa00b4d1e0f3a5b6c7d8"
C = "0123456789abcdef01234567"
RUNS = [
    RunName(A, "/data/day1/sim_uphill_rock3_run003.mcap"),
    RunName(B, "/data/day2/sim_uphill_rock3_run003.mcap"),
    RunName(C, "/data/day1/flat_rock1_run001"),  # a rosbag2 folder: no suffix
]


def test_a_bag_name_is_the_file_or_folder_name_and_its_stem_drops_every_bag_suffix() -> None:
    assert bag_name("/data/day1/x.mcap") == "x.mcap"
    assert bag_name("/data/day1/folder/") == "folder"
    assert bag_name("C:\\bags\\y.bag") == "y.bag"
    assert bag_stem("/d/x.mcap") == "x"
    assert bag_stem("/d/x.MCAP.zstd") == "x"
    assert bag_stem("/d/folder") == "folder"
    assert short_id(A) == A[:12]


@pytest.mark.parametrize("name", [A, A[:6], A[:12], f"  {A[:6]}  ", C[:4], "flat_rock1_run001",
                                  "/data/day1/flat_rock1_run001", "/data/day1/../day1/flat_rock1_run001/"])
def test_a_run_is_found_by_id_unique_prefix_bag_name_or_path(name: str) -> None:
    want = A if name.strip().startswith("c7f8") else C
    assert resolve_run(name, RUNS) == want


def test_a_bag_name_with_or_without_its_suffix_finds_the_run() -> None:
    runs = RUNS[:1] + RUNS[2:]
    assert resolve_run("sim_uphill_rock3_run003.mcap", runs) == A
    assert resolve_run("sim_uphill_rock3_run003", runs) == A


def test_a_relative_path_is_resolved_against_the_working_directory(tmp_path: Path,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "bags").mkdir()
    runs = [RunName(A, str(tmp_path / "bags" / "a.mcap")), RunName(B, str(tmp_path / "other" / "a.mcap"))]
    monkeypatch.chdir(tmp_path)
    assert resolve_run(str(Path("bags") / "a.mcap"), runs) == A
    monkeypatch.chdir(tmp_path / "bags")
    assert resolve_run("./a.mcap", runs) == A
    assert resolve_run("../other/a.mcap", runs) == B


def test_a_name_several_runs_share_is_an_error_listing_each_by_short_id_and_bag_name() -> None:
    with pytest.raises(AmbiguousRunError) as caught:
        resolve_run("sim_uphill_rock3_run003", RUNS)
    err = caught.value
    assert str(err) == (f"'sim_uphill_rock3_run003' matches 2 runs: {B[:12]} "
                        f"(day2/sim_uphill_rock3_run003.mcap), {A[:12]} (day1/sim_uphill_rock3_run003.mcap); "
                        "give more of the run id or the bag's path")
    assert err.candidates == (B, A)
    assert err.name == "sim_uphill_rock3_run003"
    assert resolve_run("/data/day2/sim_uphill_rock3_run003.mcap", RUNS) == B  # the path tells them apart
    with pytest.raises(AmbiguousRunError, match=rf"'c7f8' matches 2 runs: {B[:12]} \(day2/sim_uphill"):
        resolve_run("c7f8", RUNS)  # same bag names: their folders tell them apart
    with pytest.raises(AmbiguousRunError, match=rf"'c7f8' matches 2 runs: {B[:12]} \(b.bag\), {A[:12]} "):
        resolve_run("c7f8", [RunName(A, "/d/a.bag"), RunName(B, "/d/b.bag")])


def test_an_unknown_name_says_so_and_points_to_workbench_runs() -> None:
    with pytest.raises(RunNotFoundError) as caught:
        resolve_run("nope_run", RUNS, where="the store at /s")
    assert str(caught.value) == ("no run 'nope_run' in the store at /s (no id, id prefix, bag name or path "
                                 "of a run matches it); list the runs with 'workbench runs'")
    assert isinstance(caught.value, UsageError)
    with pytest.raises(RunNotFoundError, match="matches it, and an id prefix needs at least 4 characters\\)"):
        resolve_run(A[:3], RUNS)
    with pytest.raises(RunNotFoundError, match="no run '/elsewhere/flat_rock1_run001'"):
        resolve_run("/elsewhere/flat_rock1_run001", RUNS)  # a path is a path, not a bag name
    with pytest.raises(RunNotFoundError):
        resolve_run("", RUNS)


def test_run_name_errors_are_one_line_store_errors_with_the_usage_exit_status() -> None:
    for name in ("line one\nline two", "x" * 500):
        with pytest.raises(RunNameError) as caught:
            resolve_run(name, RUNS)
        assert "\n" not in str(caught.value)
        assert len(str(caught.value)) < 300
    assert issubclass(RunNameError, StoreError)
    assert RunNotFoundError("m", "n").exit_code == AmbiguousRunError("m", "n", ()).exit_code == 2
    assert UsageError.exit_code == 2


def test_resolving_several_names_keeps_their_order_and_gives_each_run_once() -> None:
    assert resolve_runs(["flat_rock1_run001", A[:8], A, C[:5]], RUNS) == [C, A]
    assert resolve_runs([], RUNS) == []


def _commit(store: Store, run_id: str, source_path: str, rows) -> None:
    given, _ = rows("runs", 1, run_id=run_id)
    given["source_path"] = [source_path]
    with store.begin_run(run_id) as writer:
        writer.append("runs", given)
        writer.commit()


def test_the_store_resolves_names_of_its_committed_runs_and_queries_their_names(store: Store, rows) -> None:
    _commit(store, A, "/bags/sim_flat_rock1_run001.mcap", rows)
    _commit(store, B, "/bags/sim_uphill_rock2_run002/", rows)
    assert store.resolve_runs([B, "sim_flat_rock1_run001", "sim_uphill_rock2_run002"]) == [B, A]
    assert store.resolve_run("/bags/sim_flat_rock1_run001.mcap") == A
    assert [r.run_id for r in store.run_names()] == [B, A]
    with pytest.raises(AmbiguousRunError, match="'c7f8' matches 2 runs"):
        store.resolve_runs(["c7f8"])
    with pytest.raises(RunNotFoundError, match=f"no run '../runs' in the store at {store.root} "):
        store.resolve_runs(["../runs"])
    found = store.query("SELECT run_id, short_id, name, source_path FROM run_names ORDER BY name").to_pylist()
    assert found == [
        {"run_id": A, "short_id": A[:12], "name": "sim_flat_rock1_run001.mcap",
         "source_path": "/bags/sim_flat_rock1_run001.mcap"},
        {"run_id": B, "short_id": B[:12], "name": "sim_uphill_rock2_run002",
         "source_path": "/bags/sim_uphill_rock2_run002/"},
    ]
    assert [r.name for r in store.run_names()] == [r["name"] for r in reversed(found)]  # SQL == Python


def test_the_run_names_view_of_an_empty_store_is_empty_and_the_runs_view_is_unchanged(store: Store) -> None:
    names = store.query("SELECT * FROM run_names")
    assert names.column_names == ["run_id", "short_id", "name", "source_path"]
    assert names.num_rows == 0
    assert "name" not in store.query("SELECT * FROM runs").column_names
    assert store.resolve_runs([]) == []
    with pytest.raises(RunNotFoundError):
        store.resolve_run("anything")
