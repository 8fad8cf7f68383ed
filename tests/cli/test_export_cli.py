"""``workbench export-mcap`` through the CLI's one error boundary: a line per file, and one-line errors
with their exit status for an unknown run, a missing store and an output folder that cannot be written."""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from factories import make_clouds, make_wrenches, write_bag

from workbench.app.config import IngestConfig
from workbench.app.ingest import ingest
from workbench.cli.main import main


@dataclass
class Result:
    code: int
    out: str
    err: str


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two tiny factory bags ingested (no simulator: the errors need a store, not a push)."""
    root = tmp_path_factory.mktemp("export-cli")
    (root / "bags").mkdir()
    write_bag(root / "bags" / "flat_rock1_run001.bag", "ros1", make_clouds(2, 300), make_wrenches(50))
    write_bag(root / "bags" / "flat_rock2_run002.bag", "ros1", make_clouds(3, 300, seed=1),
              make_wrenches(40, seed=1))
    results = ingest([root / "bags"], root / "store", IngestConfig())
    assert all(r.status == "ingested" for r in results), results
    return root / "store"


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str]) -> Callable[..., Result]:
    def run(*args: str | Path) -> Result:
        capsys.readouterr()
        with pytest.raises(SystemExit) as exc:
            main([str(a) for a in args])
        out = capsys.readouterr()
        code = exc.value.code
        return Result(code if isinstance(code, int) else 1, out.out, out.err)

    return run


Cli = Callable[..., Result]


def test_export_mcap_writes_one_file_per_run_named_after_the_bag_and_the_layout(
        cli: Cli, store: Path, tmp_path: Path) -> None:
    res = cli("export-mcap", "flat_rock1_run001", "flat_rock2_run002.bag", "--store", store, "--out",
              tmp_path / "out")
    assert res.code == 0, res.err
    lines = res.out.splitlines()
    assert lines[0].startswith(f"wrote {tmp_path / 'out' / 'flat_rock1_run001.mcap'}  frames=2 points=")
    assert lines[1].startswith(f"wrote {tmp_path / 'out' / 'flat_rock2_run002.mcap'}  frames=3 ")
    assert "force=40" in lines[1]
    assert lines[2].startswith(f"wrote {tmp_path / 'out' / 'foxglove_layout.json'}")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "flat_rock1_run001.mcap", "flat_rock2_run002.mcap", "foxglove_layout.json"]


def test_an_unknown_run_is_a_one_line_usage_error(cli: Cli, store: Path, tmp_path: Path) -> None:
    res = cli("export-mcap", "no_such_run", "--store", store, "--out", tmp_path / "out")
    assert res.code == 2
    [line] = res.err.splitlines()
    assert line.startswith("workbench: error: ")
    assert "no_such_run" in line
    assert str(store) in line
    assert not (tmp_path / "out").exists()  # nothing written before the runs are known


def test_a_missing_store_is_a_one_line_error(cli: Cli, tmp_path: Path) -> None:
    res = cli("export-mcap", "flat_rock1_run001", "--store", tmp_path / "nowhere", "--out", tmp_path / "out")
    assert res.code == 1
    [line] = res.err.splitlines()
    assert f"no store at {tmp_path / 'nowhere'}" in line


@pytest.mark.parametrize("where", ["a file", "below a file"])
def test_an_output_folder_that_cannot_be_written_is_a_one_line_error(
        cli: Cli, store: Path, tmp_path: Path, where: str) -> None:
    blocker = tmp_path / "taken"
    blocker.write_text("not a folder")
    out = blocker if where == "a file" else blocker / "sub"
    res = cli("export-mcap", "flat_rock1_run001", "--store", store, "--out", out)
    assert res.code == 1
    [line] = res.err.splitlines()
    assert line.startswith("workbench: error: ")
    assert str(out) in line
    assert "--out" in line
    assert "Traceback" not in res.out + res.err


def test_rrd_without_the_rerun_extra_is_a_one_line_error_naming_the_extra(
        cli: Cli, store: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun raises ImportError
    res = cli("export-mcap", "flat_rock1_run001", "--store", store, "--out", tmp_path / "out",
              "--format", "rrd")
    assert res.code == 1
    [line] = res.err.splitlines()
    assert "'rerun' extra" in line
    assert not (tmp_path / "out").exists()


def test_two_bags_of_one_name_get_two_files(tmp_path: Path) -> None:
    from workbench.app.export import ExportSetup, export_runs
    from workbench.store import Store

    for folder, seed in (("day1", 0), ("day2", 1)):
        (tmp_path / folder).mkdir()
        write_bag(tmp_path / folder / "push.bag", "ros1", make_clouds(1, 200, seed=seed),
                  make_wrenches(20, seed))
    ingest([tmp_path / "day1", tmp_path / "day2"], tmp_path / "store", IngestConfig())
    ids = Store.open(tmp_path / "store").run_ids()
    res = export_runs(tmp_path / "store", ExportSetup(runs=tuple(ids), out=tmp_path / "out"))
    assert [r.path.name for r in res.exported] == ["push.mcap", f"push-{ids[1][:12]}.mcap"]
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(
        ["foxglove_layout.json", "push.mcap", f"push-{ids[1][:12]}.mcap"])  # no temporary file left
