"""Labels parsed out of bag names with a pattern like '{terrain}_{rock}_run{n}'."""

from __future__ import annotations

import pytest

from workbench.label import LabelInputError, NamePattern


@pytest.mark.parametrize(("name", "expected"), [
    ("flat_rock3_run12", {"terrain": "flat", "rock": "rock3"}),
    ("sim_uphill_rock0_run000", {"terrain": "uphill", "rock": "rock0"}),
    ("2023-05-01_Downhill_r-7_run3", {"terrain": "downhill", "rock": "r-7"}),
    ("flat_rock3", None),
    ("flat_rock3_runX", None),
])
def test_the_study_pattern_finds_terrain_and_rock_in_bag_names(name: str,
                                                                expected: dict[str, str] | None) -> None:
    assert NamePattern.compile("{terrain}_{rock}_run{n}").parse(name) == expected


def test_a_placeholder_may_carry_its_own_regex() -> None:
    pattern = NamePattern.compile("{terrain}_{rock:rock_[0-9]+}_{outcome}")
    assert pattern.parse("flat_rock_7_moved") == {"terrain": "flat", "rock": "rock_7", "outcome": "moved"}


def test_a_match_starts_at_a_word_not_inside_one() -> None:
    assert NamePattern.compile("flat_{rock}").parse("notflat_r1") is None


@pytest.mark.parametrize(("pattern", "message"), [
    ("run{n}", "captures no label field"),
    ("{terrain}_{terrain}", "twice"),
    ("{terrain}_{rock", "unbalanced"),
    ("{terrain}_{rock:(}", "not a regular expression"),
])
def test_a_malformed_pattern_is_refused(pattern: str, message: str) -> None:
    with pytest.raises(LabelInputError, match=message):
        NamePattern.compile(pattern)


@pytest.mark.parametrize(("pattern", "example"), [
    ("{terrain}_{rock}_run{n}", "flat_rock1_run1"),
    ("sim_{terrain}_{rock}_{date}", "sim_flat_rock1_x"),
    ("{terrain}_{rock:r[0-9]}", None),  # its own regex rejects the stock rock id: no example to show
])
def test_a_pattern_shows_a_name_it_matches(pattern: str, example: str | None) -> None:
    compiled = NamePattern.compile(pattern)
    assert compiled.example() == example
    if example is not None:
        assert compiled.parse(example) is not None
