"""The label vocabulary: the committed schema files, allowed values, and project extensions."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from workbench.core import ConfigError
from workbench.label import LabelInputError, Vocabulary, load_vocabulary, write_label_schema_files

REPO = Path(__file__).resolve().parents[2]
COMMITTED = REPO / "schemas" / "labels"


def test_the_committed_label_schemas_are_generated_from_the_code(tmp_path: Path) -> None:
    generated = write_label_schema_files(tmp_path)
    assert {p.name for p in generated} == {"vocabulary.v1.json", "labels.v1.json"}
    for path in generated:
        committed = COMMITTED / path.name
        assert committed.is_file(), f"{committed} is missing: run 'python -m workbench.label'"
        assert committed.read_text() == path.read_text(), (
            f"{committed} differs from the code: run 'python -m workbench.label' (and bump the vocabulary "
            "version if values were removed or renamed)")


def test_the_regeneration_command_writes_the_schema_files(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "workbench.label", str(tmp_path)], capture_output=True,
                         text=True, check=True)
    assert out.stderr == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["labels.v1.json", "vocabulary.v1.json"]


def test_the_built_in_vocabulary_is_the_studys() -> None:
    vocab = Vocabulary()
    assert vocab.terrain == ("flat", "uphill", "downhill")
    assert vocab.outcome == ("moved", "not_moved", "unclear")
    assert vocab.check("rock", "rock_12") == "rock_12"


@pytest.mark.parametrize(("field", "value", "allowed"), [
    ("terrain", "steep", "flat, uphill, downhill"),
    ("outcome", "maybe", "moved, not_moved, unclear"),
    ("rock", "../etc", "ids matching"),
    ("valid", "perhaps", "true or false"),
    ("window", "5 1", "START < END"),
])
def test_a_bad_value_is_refused_with_the_allowed_ones(field: str, value: str, allowed: str) -> None:
    with pytest.raises(LabelInputError, match="allowed") as exc:
        Vocabulary().parse(field, value)
    assert allowed in str(exc.value)
    assert exc.value.exit_code == 2


def test_text_parses_into_typed_values_and_empty_text_unsets() -> None:
    vocab = Vocabulary()
    assert vocab.parse("valid", "No") is False
    assert vocab.parse("valid", "yes") is True
    assert vocab.parse("window", "10, 20") == (10, 20)
    assert vocab.parse("terrain", "") is None
    with pytest.raises(LabelInputError, match="unknown label field"):
        vocab.parse("colour", "red")


def test_a_project_config_adds_values_to_the_vocabulary(tmp_path: Path) -> None:
    cfg = tmp_path / "project.toml"
    cfg.write_text('[labels]\nextra_terrain = ["gravel"]\nextra_outcome = ["tipped"]\nrocks = ["r1", "r2"]\n')
    vocab = load_vocabulary(cfg)
    assert vocab.terrain == ("flat", "uphill", "downhill", "gravel")
    assert vocab.check("outcome", "tipped") == "tipped"
    with pytest.raises(LabelInputError, match="allowed r1, r2"):
        vocab.check("rock", "r3")


@pytest.mark.parametrize(("text", "message"), [
    ('extra_terrain = ["flat"]', "repeats"),
    ('extra_terrain = ["Gravel Pit"]', "not a label word"),
    ('rock_pattern = "("', "not a regular expression"),
    ('colours = ["red"]', "unknown key"),
])
def test_a_bad_labels_section_names_the_problem(tmp_path: Path, text: str, message: str) -> None:
    cfg = tmp_path / "project.toml"
    cfg.write_text(f"[labels]\n{text}\n")
    with pytest.raises(ConfigError, match=message):
        load_vocabulary(cfg)
