"""Run labels: a person's labels win, then the simulator's truth sidecar, then the bag's name."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa
import pytest

from workbench.analysis import labels_from_name, labels_from_truth, resolve_labels, truth_sidecar


@pytest.mark.parametrize(("name", "expected"), [
    ("/data/2024_03_01_uphill_rock3_take2.bag", {"terrain": "uphill", "rock": "rock3"}),
    ("/data/sim_flat_rock0_run007", {"terrain": "flat", "rock": "rock0"}),
    ("/data/sim_downhill_rock8_run012.mcap", {"terrain": "downhill", "rock": "rock8"}),
    ("/data/Field-Test_DOWNHILL_Rock1.db3", {"terrain": "downhill", "rock": "rock1"}),
    ("/data/rock5_on_gravel.bag", {"rock": "rock5"}),
    ("/data/flatland_run.bag", {}),
    ("/data/rosbag2_2024_05_01/", {}),
])
def test_terrain_and_rock_are_read_from_the_study_naming_pattern(name: str, expected: dict[str, str]) -> None:
    assert labels_from_name(name) == expected


def _sidecar(folder: Path, name: str, **truth: object) -> None:
    (folder / f"{name}.truth.json").write_text(json.dumps(truth), encoding="utf-8")


@pytest.mark.parametrize("bag", ["sim_flat_rock2_run001", "sim_flat_rock2_run001.bag",
                                 "sim_flat_rock2_run001.mcap"])
def test_the_simulator_sidecar_is_found_beside_a_bag_file_or_folder(tmp_path: Path, bag: str) -> None:
    _sidecar(tmp_path, "sim_flat_rock2_run001", rock="rock2", terrain="downhill", moved=True, mass_kg=5.1)
    path = str(tmp_path / bag)
    assert truth_sidecar(path) == tmp_path / "sim_flat_rock2_run001.truth.json"
    assert labels_from_truth(path) == {"terrain": "downhill", "rock": "rock2", "outcome": "moved"}


def test_a_broken_sidecar_is_ignored_and_the_name_is_used(tmp_path: Path) -> None:
    (tmp_path / "sim_flat_rock2_run001.truth.json").write_text("{not json", encoding="utf-8")
    [label] = resolve_labels([("r1", str(tmp_path / "sim_flat_rock2_run001"))])
    assert (label.terrain, label.rock, label.label_source) == ("flat", "rock2", "name")


def test_a_persons_label_wins_field_by_field_and_invalid_runs_are_marked(tmp_path: Path) -> None:
    _sidecar(tmp_path, "sim_uphill_rock1_run000", rock="rock1", terrain="uphill", moved=False)
    view = pa.table({"run_id": ["a", "b"], "terrain": ["flat", None], "rock": [None, None],
                     "outcome": ["moved", None], "valid": [True, False], "window_start_ns": [10, None],
                     "window_end_ns": [20, None], "note": [None, "sensor unplugged"]})
    runs = [("a", str(tmp_path / "sim_uphill_rock1_run000")), ("b", "/x/flat_rock4_take1.bag"),
            ("c", "/x/unnamed.bag")]
    a, b, c = resolve_labels(runs, view)
    assert (a.terrain, a.rock, a.outcome, a.valid) == ("flat", "rock1", "moved", True)
    assert (a.window_start_ns, a.window_end_ns) == (10, 20)
    assert (a.label_source, a.outcome_source) == ("labels", "labels")
    assert (b.terrain, b.rock, b.valid, b.outcome) == ("flat", "rock4", False, None)
    assert (c.terrain, c.rock, c.valid, c.label_source, c.outcome_source) == (None, None, True, "none", None)
