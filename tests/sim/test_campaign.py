"""Whole campaigns: names that carry terrain, rock and run, byte-identical whatever the job count."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from workbench.core import SimError
from workbench.sim import CAMPAIGN_FILE, simulate_campaign, truth_path


def _tree(path: Path) -> dict[str, bytes]:
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_a_campaign_is_the_same_bytes_with_one_or_two_jobs(tmp_path: Path) -> None:
    done: list[int] = []
    serial = simulate_campaign(3, tmp_path / "serial", "ros1", seed=9, jobs=1)
    parallel = simulate_campaign(3, tmp_path / "parallel", "ros1", seed=9, jobs=2,
                                 on_done=lambda i, _: done.append(i))
    assert sorted(done) == [0, 1, 2]
    assert [p.name for p in serial] == [p.name for p in parallel]
    assert _tree(tmp_path / "serial") == _tree(tmp_path / "parallel")
    for i, path in enumerate(serial):
        assert re.fullmatch(rf"sim_(uphill|flat|downhill)_rock{i}_run{i:03d}\.bag", path.name)
        sidecar = truth_path(path.parent, path.name.removesuffix(".bag"))
        truth = json.loads(sidecar.read_text(encoding="utf-8"))
        assert truth["run"] == i
        assert path.name.startswith(f"sim_{truth['terrain']}_{truth['rock']}_")
    record = json.loads((tmp_path / "serial" / CAMPAIGN_FILE).read_text(encoding="utf-8"))
    assert record["seed"] == 9
    assert record["runs"] == [p.name for p in serial]
    heights = np.asarray(record["terrain_map"]["heights_0p1mm"])
    assert heights.shape == (201, 201)


def test_a_campaign_needs_at_least_one_run_and_a_known_format(tmp_path: Path) -> None:
    with pytest.raises(SimError, match="n_runs"):
        simulate_campaign(0, tmp_path, "ros1")
    with pytest.raises(SimError, match="unknown bag format"):
        simulate_campaign(1, tmp_path, "rosbag3")  # type: ignore[arg-type]


@pytest.mark.slow
def test_a_folder_with_the_same_campaign_is_reused_and_extended_and_another_is_refused_up_front(
        tmp_path: Path) -> None:
    out = tmp_path / "camp"
    first = simulate_campaign(2, out, "mcap", seed=4, jobs=1)
    before = _tree(out)
    mtimes = {p: p.stat().st_mtime_ns for p in first}
    again = simulate_campaign(2, out, "mcap", seed=4, jobs=1)  # same campaign: nothing simulated
    assert again == first
    assert {p: p.stat().st_mtime_ns for p in again} == mtimes
    assert _tree(out) == before
    bigger = simulate_campaign(3, out, "mcap", seed=4, jobs=1)  # one more run, the two kept
    assert bigger[:2] == first
    assert {p: p.stat().st_mtime_ns for p in bigger[:2]} == mtimes
    fresh = simulate_campaign(3, tmp_path / "fresh", "mcap", seed=4, jobs=1)
    assert _tree(out) == _tree(fresh[0].parent)  # the extended folder is what one go writes
    with pytest.raises(SimError, match=r"holds another campaign \(seed 4, format mcap"):
        simulate_campaign(3, out, "mcap", seed=5, jobs=1)
    (out / CAMPAIGN_FILE).unlink()
    with pytest.raises(SimError, match=r"no campaign.json \(an interrupted campaign\?\)"):
        simulate_campaign(3, out, "mcap", seed=4, jobs=1)
