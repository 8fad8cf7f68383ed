"""The simulate and demo use cases: MuJoCo campaigns written as real bags, and the built-in demo.

The demo is the main job on built-in data: simulate a campaign, ingest it through the same path as
field data, and summarise the store. Later stages (labels from the simulator's ground truth, model
fit, report) join it as their issues land.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from workbench.app.config import IngestConfig
from workbench.app.ingest import IngestResult, ingest
from workbench.app.perception import PerceptionConfig
from workbench.core import load_config
from workbench.sim import BagFormatName, SimConfig, simulate_campaign
from workbench.store import Store

__all__ = ["DemoResult", "load_sim_config", "run_demo", "simulate"]


def load_sim_config(path: Path | None) -> SimConfig:
    """The ``[sim]`` section of a TOML file (defaults when ``path`` is None)."""
    return load_config(SimConfig, path, section="sim")


def simulate(n_runs: int, out_dir: Path, fmt: BagFormatName, seed: int, config: SimConfig, jobs: int,
             on_done: Callable[[int, Path], None] | None = None) -> list[Path]:
    """Simulate ``n_runs`` experiments into ``out_dir`` (bags plus ``<bag>.truth.json`` sidecars)."""
    return simulate_campaign(n_runs, out_dir, fmt, seed, config, jobs, on_done=on_done)


@dataclass
class DemoResult:
    """What the demo made and how long each stage took (seconds)."""

    out_dir: Path
    bags: list[Path]
    store: Path
    ingest_results: list[IngestResult]
    stage_s: dict[str, float] = field(default_factory=dict)
    summary: list[dict[str, object]] = field(default_factory=list)


def run_demo(n_runs: int, out_dir: Path, *, seed: int = 0, jobs: int = 2,
             on_stage: Callable[[str], None] | None = None,
             on_done: Callable[[int, Path], None] | None = None) -> DemoResult:
    """Simulate ``n_runs`` experiments to ``out_dir/bags``, ingest them into ``out_dir/store``."""
    say = on_stage or (lambda _s: None)
    stage_s: dict[str, float] = {}
    bags_dir, store_dir = out_dir / "bags", out_dir / "store"
    t = time.perf_counter()
    say(f"simulating {n_runs} pushing experiments into {bags_dir}")
    bags = simulate(n_runs, bags_dir, "ros2-mcap", seed, SimConfig(), jobs, on_done=on_done)
    stage_s["simulate"] = time.perf_counter() - t
    t = time.perf_counter()
    say(f"ingesting {len(bags)} bags into {store_dir}")
    results = ingest(bags, store_dir, IngestConfig(), jobs=jobs, perception=PerceptionConfig())
    stage_s["ingest"] = time.perf_counter() - t
    store = Store.open(store_dir, readonly=True)
    summary = store.query(
        "WITH peak AS (SELECT run_id, max(sqrt(fx*fx + fy*fy + fz*fz)) AS f FROM wrench GROUP BY run_id), "
        "target AS (SELECT run_id, count(*) AS n_target, median(volume_m3) AS v, median(theta_rad) AS th "
        "FROM obstacles WHERE is_target GROUP BY run_id) "
        "SELECT regexp_extract(r.source_path, '[^/]+$') AS run, r.n_frames, r.health, "
        "round(peak.f, 2) AS peak_force_n, target.n_target AS target_frames, "
        "round(target.v * 1000, 2) AS volume_l, round(degrees(target.th), 1) AS theta_deg "
        "FROM runs r LEFT JOIN peak USING (run_id) LEFT JOIN target USING (run_id) "
        "ORDER BY run").to_pylist()
    return DemoResult(out_dir, bags, store_dir, results, stage_s, summary)
