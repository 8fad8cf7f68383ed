"""``workbench label``: every subcommand, one-line errors with exit status 2, all-or-nothing batches."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from workbench.store import Store

Cli = Callable[..., Any]  # the cli fixture of conftest.py
APP = ("from workbench.cli.main import app, main\nfrom workbench.cli.cmd_label import label_app\n"
       "app.add_group(label_app, name='label')\nmain()\n")


def run_ids(store_root: Path) -> dict[str, str]:
    rows = Store.open(store_root, readonly=True).query("SELECT run_id, source_path FROM runs").to_pylist()
    return {Path(r["source_path"]).stem: r["run_id"] for r in rows}


def events(store_root: Path) -> int:
    return len(Store.open(store_root, readonly=True).labels.history())


def test_set_then_show_gives_the_label_back_as_text_and_json(cli: Cli, store_root: Path) -> None:
    res = cli("label", "set", "flat_rock1_run001.bag", "--terrain", "flat", "--rock", "rock1", "--outcome",
              "moved", "--invalid", "--window", "0.1", "0.3", "--note", "slipped", "--store", store_root,
              "--author", "ana")
    assert res.code == 0, res.err
    assert "changed 6 labels of 1 run" in res.out
    shown = cli("label", "show", "flat_rock1_run001", "--store", store_root, "--json")
    label = json.loads(shown.out)
    assert (label["terrain"], label["rock"], label["outcome"], label["valid"], label["note"]) == (
        "flat", "rock1", "moved", False, "slipped")
    assert (label["window_start_s"], label["window_end_s"]) == (0.1, 0.3)
    assert label["author"] == "ana"
    assert label["labelled"] is True
    text = cli("label", "show", run_ids(store_root)["flat_rock1_run001"][:8], "--store", store_root)
    assert "terrain          flat" in text.out


def test_a_bad_value_is_one_line_listing_the_allowed_values_and_nothing_is_written(cli: Cli,
                                                                                 store_root: Path) -> None:
    res = cli("label", "set", "flat_rock1_run001", "--terrain", "flat", "--outcome", "movd", "--store",
              store_root)
    assert res.code == 2
    assert res.err.strip() == "workbench: error: bad outcome 'movd': allowed moved, not_moved, unclear"
    assert events(store_root) == 0


def test_an_unknown_run_or_nothing_to_set_is_a_usage_error(cli: Cli, store_root: Path) -> None:
    unknown = cli("label", "set", "no_such_run", "--terrain", "flat", "--store", store_root)
    assert unknown.code == 2
    assert "no run 'no_such_run' in the store" in unknown.err
    nothing = cli("label", "set", "flat_rock1_run001", "--store", store_root)
    assert nothing.code == 2
    assert "nothing to set" in nothing.err


def test_set_can_clear_a_field_and_a_window_in_nanoseconds(cli: Cli, store_root: Path) -> None:
    cli("label", "set", "flat_rock1_run001", "--note", "x", "--store", store_root)
    res = cli("label", "set", "flat_rock1_run001", "--clear", "note", "--window", "1700000000100000000ns",
              "1700000000200000000ns", "--store", store_root)
    assert res.code == 0, res.err
    label = json.loads(cli("label", "show", "flat_rock1_run001", "--store", store_root, "--json").out)
    assert label["note"] is None
    assert (label["window_start_ns"], label["window_end_ns"]) == (1700000000100000000, 1700000000200000000)


def test_list_shows_every_run_and_filters_unlabelled_or_by_sql(cli: Cli, store_root: Path) -> None:
    cli("label", "set", "flat_rock1_run001", "--terrain", "flat", "--rock", "r1", "--outcome", "moved",
        "--store", store_root)
    cli("label", "set", "uphill_rock2_run002", "--terrain", "uphill", "--invalid", "--store", store_root)
    everything = cli("label", "list", "--store", store_root)
    assert everything.code == 0
    assert "1 of 4 listed run(s) labelled" in everything.out
    unlabelled = json.loads(cli("label", "list", "--unlabelled", "--json", "--store", store_root).out)
    assert len(unlabelled) == 3
    invalid = json.loads(cli("label", "list", "--where", "NOT valid", "--json", "--store", store_root).out)
    assert [r["name"] for r in invalid] == ["uphill_rock2_run002.bag"]
    bad = cli("label", "list", "--where", "no_such_column = 1", "--store", store_root)
    assert bad.code == 2
    assert "--where" in bad.err


def test_history_lists_who_changed_what_from_what_as_json(cli: Cli, store_root: Path) -> None:
    cli("label", "set", "flat_rock1_run001", "--terrain", "flat", "--store", store_root, "--author", "ana")
    cli("label", "set", "flat_rock1_run001", "--terrain", "uphill", "--store", store_root, "--author", "ben")
    hist = json.loads(cli("label", "history", "flat_rock1_run001", "--json", "--store", store_root).out)
    assert [(e["field"], e["previous"], e["value"], e["author"]) for e in hist] == [
        ("terrain", None, "flat", "ana"), ("terrain", "flat", "uphill", "ben")]
    assert all({"run_id", "field", "value", "previous", "author", "at"} <= e.keys() for e in hist)
    assert hist[0]["at"].endswith("+00:00")
    text = cli("label", "history", "--store", store_root)
    assert "(2 events)" in text.out


def test_undo_reverts_the_last_change_and_is_itself_in_the_history(cli: Cli, store_root: Path) -> None:
    cli("label", "set", "flat_rock1_run001", "--terrain", "flat", "--store", store_root)
    cli("label", "set", "flat_rock1_run001", "--terrain", "uphill", "--outcome", "moved",
        "--store", store_root)
    res = cli("label", "undo", "flat_rock1_run001", "--store", store_root)
    assert res.code == 0
    assert "undid 2 changes" in res.out
    label = json.loads(cli("label", "show", "flat_rock1_run001", "--json", "--store", store_root).out)
    assert (label["terrain"], label["outcome"]) == ("flat", None)
    assert events(store_root) == 5
    cli("label", "undo", "flat_rock1_run001", "--store", store_root)
    empty = cli("label", "undo", "flat_rock1_run001", "--store", store_root)
    assert empty.code == 1
    assert "no label change left to undo" in empty.err


def test_import_dry_run_shows_the_changes_and_writes_nothing(cli: Cli, store_root: Path,
                                                             tmp_path: Path) -> None:
    csv = tmp_path / "labels.csv"
    csv.write_text("run,terrain,rock,outcome,valid\nflat_rock1_run001,flat,rock1,moved,true\n"
                   "uphill_rock2_run002.bag,uphill,rock2,not_moved,no\n")
    dry = cli("label", "import", csv, "--dry-run", "--store", store_root)
    assert dry.code == 0, dry.err
    assert "would change 8 labels of 2 runs" in dry.out
    assert events(store_root) == 0
    real = cli("label", "import", csv, "--store", store_root)
    assert "changed 8 labels of 2 runs" in real.out
    assert events(store_root) == 8


def test_an_import_with_one_bad_row_writes_nothing(cli: Cli, store_root: Path, tmp_path: Path) -> None:
    csv = tmp_path / "labels.csv"
    csv.write_text("run_id,terrain,outcome\nflat_rock1_run001,flat,moved\nuphill_rock2_run002,uphill,moved\n"
                   "downhill_rock3_run003,sideways,moved\nnobody,flat,moved\n")
    res = cli("label", "import", csv, "--store", store_root)
    assert res.code == 2
    assert "row 4: bad terrain 'sideways'" in res.err
    assert "row 5: no run 'nobody' in the store" in res.err
    assert "nothing was written" in res.err
    assert events(store_root) == 0


def test_an_import_with_a_misspelt_column_or_a_run_twice_is_refused(cli: Cli, store_root: Path,
                                                                    tmp_path: Path) -> None:
    typo = tmp_path / "typo.csv"
    typo.write_text("run_id,terain\nflat_rock1_run001,flat\n")
    assert "unknown column 'terain'" in cli("label", "import", typo, "--store", store_root).err
    twice = tmp_path / "twice.csv"
    twice.write_text("run_id,rock\nflat_rock1_run001,a\nflat_rock1_run001.bag,b\n")
    assert "also in row 2" in cli("label", "import", twice, "--store", store_root).err
    assert events(store_root) == 0


def test_export_then_import_round_trips_without_a_change(cli: Cli, store_root: Path, tmp_path: Path) -> None:
    cli("label", "set", "flat_rock1_run001", "--terrain", "flat", "--window", "0.1", "0.2", "--invalid",
        "--note", 'commas, "quotes"', "--store", store_root)
    out = tmp_path / "labels.csv"
    res = cli("label", "export", "--out", out, "--store", store_root)
    assert res.code == 0
    assert "wrote the labels of 4 run(s)" in res.err
    assert out.read_text().splitlines()[0].startswith("run_id,source,terrain,rock,outcome,valid")
    again = cli("label", "import", out, "--store", store_root)
    assert "no change" in again.out
    as_json = json.loads(cli("label", "export", "--format", "json", "--store", store_root).out)
    assert len(as_json) == 4
    assert next(r for r in as_json if r["terrain"])["note"] == 'commas, "quotes"'


def test_from_names_parses_labels_out_of_bag_names_and_keeps_what_is_set(cli: Cli,
                                                                         store_root: Path) -> None:
    cli("label", "set", "flat_rock1_run001", "--rock", "hand-set", "--store", store_root)
    pattern = "{terrain}_{rock}_run{n}"
    dry = cli("label", "from-names", "--pattern", pattern, "--dry-run", "--store", store_root)
    assert "would change 7 labels of 4 runs" in dry.out
    res = cli("label", "from-names", "--pattern", "{terrain}_{rock}_run{n}", "--store", store_root)
    assert res.code == 0, res.err
    assert "4 run name(s) matched the pattern, 0 did not" in res.out
    rows = json.loads(cli("label", "list", "--json", "--store", store_root).out)
    assert {(r["name"], r["terrain"], r["rock"]) for r in rows} == {
        ("flat_rock1_run001.bag", "flat", "hand-set"), ("uphill_rock2_run002.bag", "uphill", "rock2"),
        ("downhill_rock3_run003.bag", "downhill", "rock3"), ("flat_rock4_run004.bag", "flat", "rock4")}
    over = cli("label", "from-names", "--pattern", pattern, "--overwrite", "--store", store_root)
    assert "changed 1 label of 1 run" in over.out


def test_from_names_with_a_value_outside_the_vocabulary_writes_nothing(cli: Cli, store_root: Path) -> None:
    res = cli("label", "from-names", "--pattern", "{rock}_{terrain}_run{n}", "--store", store_root)
    assert res.code == 2
    assert "bad terrain 'rock1'" in res.err
    assert events(store_root) == 0


def test_labels_are_a_table_for_workbench_query(cli: Cli, store_root: Path) -> None:
    cli("label", "set", "flat_rock1_run001", "--terrain", "flat", "--invalid", "--store", store_root)
    res = cli("query", "SELECT r.source_path, l.terrain, l.valid FROM runs r JOIN labels l USING (run_id)",
              "--format", "json", "--store", store_root)
    [row] = json.loads(res.out)
    assert (Path(row["source_path"]).name, row["terrain"], row["valid"]) == (
        "flat_rock1_run001.bag", "flat", False)


def test_serve_refuses_to_bind_beyond_this_machine_without_allow_remote(cli: Cli, store_root: Path) -> None:
    res = cli("label", "serve", "--host", "0.0.0.0", "--store", store_root)
    assert res.code == 2
    assert "--allow-remote" in res.err


def test_serve_prints_its_address_and_serves_the_page(store_root: Path) -> None:
    proc = subprocess.Popen([sys.executable, "-c", APP, "label", "serve", "--port", "0", "--store",
                             str(store_root)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith(f"Labelling page for {store_root}: http://127.0.0.1:"), proc.stderr
        url = line.split(": ", 1)[1].split()[0]
        from urllib.request import urlopen

        with urlopen(url, timeout=10) as resp:
            assert b"Run labels" in resp.read()
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_label_help_is_instant_it_imports_no_heavy_library() -> None:
    code = ("import sys\nfrom workbench.cli.cmd_label import label_app\n"
            "print([m for m in ('flask', 'duckdb', 'pyarrow', 'numpy', 'open3d') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("sub", ["set", "show", "list", "history", "undo", "import", "export", "from-names",
                                 "serve"])
def test_every_subcommand_takes_a_store(cli: Cli, sub: str) -> None:
    res = cli("label", sub, "--help")
    assert res.code == 0
    assert "--store" in res.out
