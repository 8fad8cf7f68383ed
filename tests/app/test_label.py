"""The label use cases: what `workbench label` does, below its argument parsing."""

from __future__ import annotations

from pathlib import Path

import pytest
from factories import make_clouds, make_wrenches, write_bag

from workbench.app.config import IngestConfig
from workbench.app.ingest import ingest
from workbench.app.label import (
    SetRequest,
    default_author,
    export_labels,
    export_labels_to,
    import_labels,
    label_history,
    labels_from_names,
    list_labels,
    parse_window,
    serve_labels,
    set_labels,
    show_label,
    undo_label,
)
from workbench.core import UsageError
from workbench.label import LabelInputError
from workbench.store import Store


@pytest.fixture
def store(tmp_path: Path) -> Path:
    bags = tmp_path / "bags"
    bags.mkdir()
    for i, name in enumerate(("flat_rockA_run001.bag", "uphill_rockB_run002.bag", "notes.bag")):
        write_bag(bags / name, "ros1", make_clouds(1, 50, seed=i), make_wrenches(50, seed=i))
    ingest([bags], tmp_path / "store", IngestConfig())
    return tmp_path / "store"


def test_a_window_is_seconds_since_the_run_started_or_nanoseconds_with_a_suffix() -> None:
    assert parse_window(("1.5", "2"), 1_000_000_000) == (2_500_000_000, 3_000_000_000)
    assert parse_window(("17ns", "42NS"), None) == (17, 42)
    with pytest.raises(LabelInputError, match="no start time"):
        parse_window(("1", "2"), None)
    with pytest.raises(LabelInputError, match="bad window time 'soon'"):
        parse_window(("soon", "2"), 0)


def test_a_dry_run_plans_the_change_and_writes_nothing(store: Path) -> None:
    report = set_labels(store, SetRequest("flat_rockA_run001", terrain="flat"), author="ana", dry_run=True)
    assert [(p.field, p.old, p.new) for p in report.planned] == [("terrain", None, "flat")]
    assert report.dry_run
    assert label_history(store) == []


def test_setting_and_clearing_one_field_at_once_contradicts(store: Path) -> None:
    with pytest.raises(LabelInputError, match="contradict"):
        set_labels(store, SetRequest("flat_rockA_run001", terrain="flat", clear=("terrain",)), author="ana")
    with pytest.raises(UsageError, match="nothing to set"):
        set_labels(store, SetRequest("flat_rockA_run001"), author="ana")


def test_a_project_vocabulary_admits_its_extra_values(store: Path, tmp_path: Path) -> None:
    cfg = tmp_path / "project.toml"
    cfg.write_text('[labels]\nextra_terrain = ["gravel"]\n')
    with pytest.raises(LabelInputError, match=r"allowed flat, uphill, downhill$"):
        set_labels(store, SetRequest("notes.bag", terrain="gravel"), author="ana")
    set_labels(store, SetRequest("notes.bag", terrain="gravel"), author="ana", config=cfg)
    assert show_label(store, "notes")["terrain"] == "gravel"


def test_from_names_reports_the_names_that_do_not_match(store: Path) -> None:
    res = labels_from_names(store, "{terrain}_{rock}_run{n}", author="ana")
    assert res.matched == 2
    assert res.unmatched == ("notes.bag",)
    assert {(p.name, p.field, p.new) for p in res.report.planned} == {
        ("flat_rockA_run001.bag", "terrain", "flat"), ("flat_rockA_run001.bag", "rock", "rockA"),
        ("uphill_rockB_run002.bag", "terrain", "uphill"), ("uphill_rockB_run002.bag", "rock", "rockB")}


def test_an_invalid_run_drops_out_of_what_the_valid_runs_are(store: Path) -> None:
    labels_from_names(store, "{terrain}_{rock}_run{n}", author="ana")
    set_labels(store, SetRequest("uphill_rockB_run002", valid=False), author="ana")
    valid = Store.open(store, readonly=True).query(
        "SELECT r.source_path FROM runs r JOIN labels l USING (run_id) WHERE l.valid").to_pylist()
    assert [Path(r["source_path"]).name for r in valid] == ["flat_rockA_run001.bag"]
    invalid = list_labels(store, where="NOT valid").to_pylist()
    assert [r["name"] for r in invalid] == ["uphill_rockB_run002.bag"]


def test_import_of_a_dry_run_opens_the_store_read_only_and_plans_the_changes(store: Path,
                                                                            tmp_path: Path) -> None:
    csv = tmp_path / "in.csv"
    csv.write_text("run_id,outcome,window_start_ns,window_end_ns\nnotes.bag,unclear,10,20\n")
    report = import_labels(store, csv, author="ana", dry_run=True)
    assert [(p.field, p.new) for p in report.planned] == [("outcome", "unclear"), ("window", (10, 20))]
    assert not (store / "labels.sqlite").exists()
    half = tmp_path / "half.csv"
    half.write_text("run_id,window_start_ns\nnotes.bag,10\n")
    with pytest.raises(LabelInputError, match="go together"):
        import_labels(store, half, author="ana")


def test_undo_reports_what_it_restored(store: Path) -> None:
    set_labels(store, SetRequest("notes.bag", rock="r1"), author="ana")
    set_labels(store, SetRequest("notes.bag", rock="r2"), author="ana")
    report = undo_label(store, "notes.bag", author="ben")
    assert [(p.field, p.old, p.new) for p in report.planned] == [("rock", "r2", "r1")]
    assert [e["author"] for e in label_history(store, "notes.bag")] == ["ana", "ana", "ben"]


def test_serving_beyond_this_machine_needs_an_explicit_flag_and_warns(store: Path,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(UsageError, match="--allow-remote"):
        serve_labels(store, host="0.0.0.0")
    with pytest.raises(UsageError, match="not a TCP port"):
        serve_labels(store, port=70000)
    served: list[tuple[str, int, str]] = []
    warned: list[str] = []

    class FakeServer:  # records where it would listen instead of opening a socket on every interface
        def __init__(self, desk: object, *, author: str, host: str, port: int) -> None:
            served.append((host, port, author))

        def serve_forever(self, on_ready: object = None) -> None:
            raise KeyboardInterrupt  # Ctrl-C: serve_labels returns quietly

    monkeypatch.setattr("workbench.app.label.LabelServer", FakeServer)
    serve_labels(store, host="0.0.0.0", port=8000, allow_remote=True, author="ana@web",
                 on_warning=warned.append)
    assert len(warned) == 1
    assert "anyone who can reach" in warned[0]
    assert served == [("0.0.0.0", 8000, "ana@web")]


def test_the_author_comes_from_workbench_author(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("WORKBENCH_AUTHOR", "field-team")
    assert default_author() == "field-team"
    monkeypatch.delenv("WORKBENCH_AUTHOR")
    assert default_author()


def test_labels_are_exported_to_a_file_in_one_step_or_not_at_all(store: Path, tmp_path: Path) -> None:
    set_labels(store, SetRequest("flat_rockA_run001", terrain="flat"), author="ana")
    out = tmp_path / "labels.csv"
    out.write_text("the previous export\n", encoding="utf-8")
    assert export_labels_to(store, out) == 3
    assert out.read_text(encoding="utf-8") == export_labels(store)[0]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".labels.csv")] == []  # no temp file left
    with pytest.raises(UsageError, match=r"cannot write .*nowhere"):
        export_labels_to(store, tmp_path / "nowhere" / "labels.csv", "json")
