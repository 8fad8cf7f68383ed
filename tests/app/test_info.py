"""The info use case: every bag found is described, one that cannot be read is named with why."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from factories import make_clouds, make_wrenches, write_bag

from workbench.app.info import BagFailure, BagInfo, bag_info, describe_bags, iso_utc
from workbench.core import BagError, UsageError


def test_an_unreadable_bag_is_a_failure_and_the_others_are_still_described(tmp_path: Path) -> None:
    write_bag(tmp_path / "a.bag", "ros1", make_clouds(2, 50), make_wrenches(20))
    (tmp_path / "b.bag").write_bytes(b"this is not a bag at all")
    heard: list[BagInfo | BagFailure] = []
    report = describe_bags([tmp_path], on_bag=heard.append)
    assert list(report.entries) == heard
    [info] = report.infos
    assert isinstance(heard[1], BagFailure)
    assert heard[1].path == tmp_path / "b.bag"
    assert report.outcome == "failed"
    doc = json.loads(json.dumps(info.as_dict()))
    assert (doc["format"], doc["health"], doc["n_messages"]) == ("ros1", "ok", 22)
    counts = {t["topic"]: t["n_messages"] for t in doc["topics"]}
    assert counts == {"/camera/points": 2, "/ft_sensor/wrench": 20}
    assert describe_bags([tmp_path / "a.bag"]).outcome == "ok"


def test_a_path_that_does_not_exist_is_an_error_for_the_whole_call(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="no such file"):
        describe_bags([tmp_path / "missing.bag"])


def test_a_folder_without_bags_is_the_usage_error_ingest_gives(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "notes.txt").write_text("no bag here")
    with pytest.raises(UsageError, match=f"^no bag files found in {tmp_path / 'empty'}$"):
        describe_bags([tmp_path / "empty"])


def test_start_and_end_are_the_first_and_last_message_times_as_ns_and_iso_utc(tmp_path: Path) -> None:
    wrenches = make_wrenches(20)
    write_bag(tmp_path / "a.bag", "ros1", make_clouds(2, 50), wrenches)
    doc = bag_info(tmp_path / "a.bag").as_dict()
    assert (doc["start_ns"], doc["end_ns"]) == (wrenches[0].stamp_ns, 1_700_000_000_100_000_000)
    assert (doc["start_utc"], doc["end_utc"]) == ("2023-11-14T22:13:20.000000000Z",
                                                  "2023-11-14T22:13:20.100000000Z")
    assert iso_utc(1_700_000_000_000_000_001) == "2023-11-14T22:13:20.000000001Z"
    assert iso_utc(None) is None
