"""Issue #15 item 4: a file a command writes is in the format its suffix names, unless --format says.

Before, ``workbench dataset --out data.csv`` wrote Parquet (the format defaulted to parquet whatever the
suffix). Now ``dataset --out``, ``export --out`` and ``label export --out`` take the format from the
suffix (.parquet/.pq, .csv, .json), an explicit --format wins, and a suffix that names no format (or
one the command does not write) is a one-line usage error, exit 2, before anything is written.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "analysis"))

from pushdata import linear_campaign, store_campaign

from workbench.cli.main import main


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "workbench", *args], capture_output=True, text=True,
                          check=False, timeout=300)


def run_here(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """The command in this process, through the same boundary as the console script."""
    with pytest.raises(SystemExit) as stop:
        main(list(args))
    out = capsys.readouterr()
    return int(stop.value.code or 0), out.out, out.err


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Six synthetic runs of three frames each, with push events and labels: 18 dataset rows."""
    root = tmp_path_factory.mktemp("formats") / "store"
    store_campaign(root, linear_campaign(6, 3, seed=3))
    return root


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_dataset_out_csv_writes_csv_and_json_writes_json(store: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "data.csv"
    res = run("dataset", "--store", str(store), "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert not out.read_bytes().startswith(b"PAR1")
    rows = read_csv(out)
    assert len(rows) == 18
    assert {"run_id", "frame_index", "volume_m3", "f_max_n"} <= set(rows[0])
    assert f"written to {out} (csv)" in res.stdout

    as_json = tmp_path / "data.json"
    code, stdout, err = run_here(capsys, "dataset", "--store", str(store), "--out", str(as_json), "--json")
    assert code == 0, err
    assert json.loads(stdout)["format"] == "json"
    doc = json.loads(as_json.read_text())
    assert isinstance(doc, list)
    assert len(doc) == 18
    assert [r["run_id"] for r in doc] == [r["run_id"] for r in rows]


@pytest.mark.parametrize("suffix", [".parquet", ".pq", ".PARQUET"])
def test_dataset_out_parquet_suffixes_write_parquet(store: Path, tmp_path: Path, capsys, suffix: str) -> None:
    out = tmp_path / f"data{suffix}"
    code, _out, err = run_here(capsys, "dataset", "--store", str(store), "--out", str(out))
    assert code == 0, err
    assert pq.read_table(out).num_rows == 18


def test_an_explicit_format_wins_over_the_suffix(store: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "data.parquet"
    code, _out, err = run_here(capsys, "dataset", "--store", str(store), "--out", str(out), "--format", "csv")
    assert code == 0, err
    assert len(read_csv(out)) == 18
    table = tmp_path / "runs.csv"
    code, stdout, err = run_here(capsys, "export", "runs", "--store", str(store), "--out", str(table),
                                 "--format", "json")
    assert code == 0, err
    assert len(json.loads(table.read_text())) == 6
    assert stdout.strip().endswith("(json)")


def test_an_unknown_suffix_is_a_one_line_usage_error_naming_the_file(store: Path, tmp_path: Path) -> None:
    out = tmp_path / "data.txt"
    res = run("dataset", "--store", str(store), "--out", str(out))
    assert res.returncode == 2
    [line] = res.stderr.splitlines()
    assert "data.txt" in line
    assert all(s in line for s in (".parquet", ".pq", ".csv", ".json"))
    assert "--format" in line
    assert "Traceback" not in res.stdout + res.stderr
    assert not out.exists()


def test_export_takes_the_format_from_the_suffix_too(store: Path, tmp_path: Path, capsys) -> None:
    export = ("export", "runs", "--store", str(store), "--out")
    code, _out, err = run_here(capsys, *export, str(tmp_path / "r.csv"))
    assert code == 0, err
    assert len(read_csv(tmp_path / "r.csv")) == 6
    code, _out, err = run_here(capsys, *export, str(tmp_path / "r.json"))
    assert code == 0, err
    assert len(json.loads((tmp_path / "r.json").read_text())) == 6
    code, _out, err = run_here(capsys, *export, str(tmp_path / "r.pq"))
    assert code == 0, err
    assert pq.read_table(tmp_path / "r.pq").num_rows == 6
    for name in ("frames.xlsx", "frames"):
        code, _out, err = run_here(capsys, "export", "frames", "--store", str(store), "--out",
                                   str(tmp_path / name))
        assert code == 2
        assert name in err
        assert len(err.strip().splitlines()) == 1
        assert not (tmp_path / name).exists()


def test_label_export_follows_the_suffix_and_refuses_a_format_it_does_not_write(store: Path, tmp_path: Path,
                                                                                capsys) -> None:
    out = tmp_path / "labels.json"
    code, _out, err = run_here(capsys, "label", "export", "--store", str(store), "--out", str(out))
    assert code == 0, err
    labels = json.loads(out.read_text())
    assert len(labels) == 6
    assert {"run_id", "terrain", "rock"} <= set(labels[0])
    code, _out, err = run_here(capsys, "label", "export", "--store", str(store), "--out",
                               str(tmp_path / "labels.csv"))
    assert code == 0, err
    assert len(read_csv(tmp_path / "labels.csv")) == 6
    code, _out, err = run_here(capsys, "label", "export", "--store", str(store), "--out",
                               str(tmp_path / "labels.parquet"))
    assert code == 2
    assert "labels.parquet" in err
    assert not (tmp_path / "labels.parquet").exists()
    code, stdout, err = run_here(capsys, "label", "export", "--store", str(store))  # standard output: CSV
    assert code == 0, err
    assert stdout.splitlines()[0].startswith("run_id")
