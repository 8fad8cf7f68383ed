"""The command line: status lines, exit codes, one-line errors, output formats."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from factories import make_clouds, make_wrenches, write_bag


def run(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "workbench", *args], capture_output=True, text=True,
                          check=False, env=env, timeout=300)


@pytest.fixture
def bags(tmp_path: Path) -> Path:
    folder = tmp_path / "bags"
    folder.mkdir()
    write_bag(folder / "a.bag", "ros1", make_clouds(2, 100), make_wrenches(20))
    write_bag(folder / "b.mcap", "mcap-ros2", make_clouds(1, 100, seed=1), make_wrenches(10, seed=1))
    return folder


def test_help_does_not_import_heavy_libraries() -> None:
    code = ("import sys, workbench.cli\n"
            "heavy = [m for m in ('open3d', 'sklearn', 'mujoco', 'duckdb', 'pyarrow', 'pandas', 'rosbags')"
            " if m in sys.modules]\nprint(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    assert run("--help").returncode == 0


def test_ingest_prints_one_status_line_per_input_and_runs_lists_them(tmp_path: Path, bags: Path) -> None:
    store = tmp_path / "store"
    res = run("ingest", str(bags), "--store", str(store))
    assert res.returncode == 0, res.stderr
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith(("ok", "exists", "FAILED", "DAMAGED"))]
    assert len(lines) == 2
    listed = run("runs", "--store", str(store), "--json")
    runs = json.loads(listed.stdout)
    assert sorted(r["n_frames"] for r in runs) == [1, 2]
    again = run("ingest", str(bags), "--store", str(store))
    assert again.stdout.count("exists") == 2


def test_an_unreadable_file_gets_a_one_line_error_and_the_others_are_still_ingested(
        tmp_path: Path, bags: Path) -> None:
    (bags / "broken.bag").write_bytes(b"this is not a bag at all")
    store = tmp_path / "store"
    res = run("ingest", str(bags), "--store", str(store))
    assert res.returncode == 1
    failed = [ln for ln in res.stdout.splitlines() if ln.startswith("FAILED")]
    assert len(failed) == 1
    assert "broken.bag" in failed[0]
    assert "Traceback" not in res.stdout + res.stderr
    assert len(json.loads(run("runs", "--store", str(store), "--json").stdout)) == 2


def test_a_truncated_bag_is_stored_as_far_as_it_goes_and_exits_3(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "full.bag", "ros1", make_clouds(20, 3000), make_wrenches(400))
    data = bag.read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: len(data) * 2 // 3])
    res = run("ingest", str(cut), "--store", str(tmp_path / "store"))
    assert res.returncode == 3, res.stdout + res.stderr
    assert "DAMAGED" in res.stdout
    assert "Traceback" not in res.stdout + res.stderr
    [row] = json.loads(run("runs", "--store", str(tmp_path / "store"), "--json").stdout)
    assert row["health"] == "damaged"
    assert 0 < row["n_messages_read"] < 420


def test_an_unknown_topic_is_a_usage_error_naming_it(tmp_path: Path, bags: Path) -> None:
    res = run("ingest", str(bags), "--store", str(tmp_path / "s"), "--topics", "/nope")
    assert res.returncode == 2
    assert "/nope" in res.stderr
    assert res.stderr.count("\n") == 1


def test_commands_on_a_missing_store_say_so_in_one_line(tmp_path: Path) -> None:
    res = run("runs", "--store", str(tmp_path / "nowhere"))
    assert res.returncode == 1
    assert "nowhere" in res.stderr
    assert "Traceback" not in res.stderr
    trace = run("--traceback", "runs", "--store", str(tmp_path / "nowhere"))
    assert "Traceback" in trace.stderr


def test_query_prints_json_csv_and_tables(tmp_path: Path, bags: Path) -> None:
    store = tmp_path / "store"
    run("ingest", str(bags), "--store", str(store))
    sql = "SELECT count(*) AS n, min(fx) < max(fx) AS spread FROM wrench"
    as_json = run("query", sql, "--store", str(store), "--format", "json")
    assert json.loads(as_json.stdout) == [{"n": 30, "spread": True}]
    as_csv = run("query", sql, "--store", str(store), "--format", "csv")
    assert as_csv.stdout.splitlines() == ["n,spread", "30,True"]
    bad = run("query", "SELECT * FROM no_such_table", "--store", str(store))
    assert bad.returncode == 1
    assert "no_such_table" in bad.stderr


@pytest.mark.parametrize("fmt", ["parquet", "csv", "json"])
def test_export_writes_a_table_to_a_file(tmp_path: Path, bags: Path, fmt: str) -> None:
    store = tmp_path / "store"
    run("ingest", str(bags), "--store", str(store))
    out = tmp_path / f"wrench.{fmt}"
    res = run("export", "wrench", "--format", fmt, "--out", str(out), "--store", str(store))
    assert res.returncode == 0, res.stderr
    if fmt == "json":
        assert len(json.loads(out.read_text())) == 30
    elif fmt == "csv":
        assert len(out.read_text().splitlines()) == 31
    else:
        import pyarrow.parquet as pq

        assert pq.read_table(out).num_rows == 30


def test_info_describes_topics_and_counts(bags: Path) -> None:
    res = run("info", str(bags / "a.bag"), "--json")
    assert res.returncode == 0, res.stderr
    [obj] = json.loads(res.stdout)
    topics = {t["topic"]: t for t in obj["topics"]}
    assert topics["/camera/points"]["n_messages"] == 2
    assert topics["/ft_sensor/wrench"]["n_messages"] == 20
    assert obj["format"] == "ros1"


def test_info_names_an_unreadable_bag_in_one_line_and_still_describes_the_others(bags: Path) -> None:
    (bags / "broken.bag").write_bytes(b"this is not a bag at all")
    res = run("info", str(bags))
    assert res.returncode == 1
    [failed] = res.stderr.splitlines()
    assert failed.startswith("FAILED")
    assert "broken.bag" in failed
    assert res.stdout.count("path:") == 2
    as_json = run("info", str(bags), "--json")
    assert as_json.returncode == 1
    assert [Path(o["path"]).name for o in json.loads(as_json.stdout)] == ["a.bag", "b.mcap"]


def test_a_bad_feature_parameter_is_named_with_its_allowed_range(tmp_path: Path, bags: Path) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[features.cluster]\neps_m = -1.0\n")
    res = run("ingest", str(bags), "--store", str(tmp_path / "s"), "--config", str(cfg))
    assert res.returncode == 2
    assert "eps_m" in res.stderr
    assert "-1" in res.stderr
    assert "(0, inf)" in res.stderr
    assert res.stderr.count("\n") == 1
    assert not (tmp_path / "s").exists() or not any((tmp_path / "s" / "runs").glob("*"))


def test_features_command_computes_features_for_runs_ingested_without_them(
        tmp_path: Path, bags: Path) -> None:
    store = tmp_path / "store"
    assert run("ingest", str(bags), "--store", str(store), "--no-features").returncode == 0
    first = run("features", "--store", str(store))
    assert first.returncode == 0, first.stderr
    assert first.stdout.count("computed") == 2
    again = run("features", "--store", str(store))
    assert again.stdout.count("exists") == 2
    other = run("features", "--store", str(store), "--profile", "study-code")
    assert other.stdout.count("computed") == 2
    bad = run("features", "--store", str(store), "--profile", "nope")
    assert bad.returncode == 2
    assert "study-code" in bad.stderr


USAGE_ERRORS = {
    "a misspelt command": (["ingets", "x"], "No such command 'ingets'"),
    "a misspelt option": (["ingest", "x", "--stor", "y"], "No such option: --stor"),
    "a bag format that does not exist": (["simulate", "--format", "ros3", "--out", "o"], "'ros3'"),
    "a count that is not a number": (["simulate", "--runs", "two", "--out", "o"], "'--runs'"),
    "a missing run": (["label", "undo"], "Missing argument"),
    "a split that does not exist": (["fit", "--split", "sideways"], "'sideways'"),
    "a missing SQL statement": (["query"], "Missing argument"),
}


@pytest.mark.parametrize("case", USAGE_ERRORS, ids=list(USAGE_ERRORS))
def test_a_usage_error_exits_2_with_a_short_message_and_no_traceback(tmp_path: Path, case: str) -> None:
    args, reason = USAGE_ERRORS[case]
    res = subprocess.run([sys.executable, "-m", "workbench", *args], capture_output=True, text=True,
                         cwd=tmp_path, timeout=120, check=False)
    assert res.returncode == 2, res.stderr
    assert reason in res.stderr
    assert "Traceback" not in res.stderr + res.stdout
    assert len(res.stderr.strip().splitlines()) <= 5
    assert not list(tmp_path.iterdir())  # nothing was created


def test_traceback_flag_shows_the_traceback_of_a_usage_error(tmp_path: Path) -> None:
    res = subprocess.run([sys.executable, "-m", "workbench", "--traceback", "ingets", "x"],
                         capture_output=True, text=True, cwd=tmp_path, timeout=120, check=False)
    assert res.returncode != 0
    assert "Traceback" in res.stderr
