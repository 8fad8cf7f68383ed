"""``workbench info``: a folder without bags is a usage error like ingest's; text shows start and end."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from factories import T0_NS, make_clouds, make_wrenches, write_bag


def run(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "workbench", *map(str, args)], capture_output=True,
                          text=True, check=False, timeout=120)


def test_info_on_a_folder_without_bags_says_so_in_one_line_and_exits_2_like_ingest(tmp_path: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "README.txt").write_text("no bags here")
    res = run("info", empty)
    assert res.returncode == 2
    assert res.stdout == ""
    assert res.stderr.strip() == f"workbench: error: no bag files found in {empty}"
    ingest = run("ingest", empty, "--store", tmp_path / "store")
    assert (ingest.returncode, ingest.stderr) == (res.returncode, res.stderr)


def test_text_info_shows_start_and_end_as_iso_utc_and_nanoseconds_as_json_does(tmp_path: Path) -> None:
    wrenches = make_wrenches(10, hz=4.0)  # 0 .. 2.25 s after T0
    bag = write_bag(tmp_path / "a.mcap", "ros2-mcap", make_clouds(1, 10), wrenches)
    res = run("info", bag)
    assert res.returncode == 0, res.stderr
    lines = {ln.split(":", 1)[0]: ln.split(":", 1)[1].strip() for ln in res.stdout.splitlines() if ":" in ln}
    end_ns = wrenches[-1].stamp_ns
    assert lines["start"] == f"2023-11-14T22:13:20.000000000Z ({T0_NS} ns)"
    assert lines["end"] == f"2023-11-14T22:13:22.250000000Z ({end_ns} ns)"
    assert lines["duration"] == "2.250 s"
    [doc] = json.loads(run("info", bag, "--json").stdout)
    assert (doc["start_ns"], doc["end_ns"]) == (T0_NS, end_ns)
    assert (doc["start_utc"], doc["end_utc"]) == ("2023-11-14T22:13:20.000000000Z",
                                                  "2023-11-14T22:13:22.250000000Z")
