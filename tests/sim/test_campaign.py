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
