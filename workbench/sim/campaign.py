"""A whole simulated campaign: ``n_runs`` experiments written as bags, in parallel, deterministic.

Files in ``out_dir``: one bag per run named ``sim_<terrain>_<rock>_run<NNN>`` (``.bag``, a rosbag2
directory, or ``.mcap``; see :func:`workbench.sim.bagwriter.bag_path`), its
``<name>.truth.json`` sidecar, and ``campaign.json`` (seed, format, effective config, the run list,
and the terrain: generator settings, features and the height map itself in 0.1 mm units, bottom row
first). Run ``i`` depends only on (config, seed, i), so the same seed gives byte-identical bags for
any ``jobs``. So a folder that already holds a finished campaign of the same seed, format and
config is reused: its runs are kept (not simulated again) and only missing ones are added, which
makes a second ``workbench demo`` fast; a folder holding anything else is refused before any run
is simulated.
"""

from __future__ import annotations

import functools
import json
import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np

from workbench.core import SimError, config_hash, config_to_dict
from workbench.sim.bagwriter import (
    BAG_FORMATS,
    BagFormatName,
    bag_path,
    remove_partial_bags,
    truth_json,
    truth_path,
    write_experiment,
)
from workbench.sim.config import SimConfig
from workbench.sim.experiment import (
    TRUTH_SCHEMA,
    campaign_height_map,
    plan_run,
    run_name,
    simulate_experiment,
)
from workbench.store import write_text_atomic

__all__ = ["CAMPAIGN_FILE", "RunMap", "simulate_campaign"]

CAMPAIGN_FILE = "campaign.json"

RunMap = Callable[[Callable[[int], str], Sequence[int], Callable[[int, str], None]], None]
"""An executor the caller picks for the runs to simulate: called with the work of one run (run
index -> the bag's path, picklable), the run indices, and what to call with (index, path) as each
finishes, in index order."""


def _limit_threads() -> None:
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        return
    threadpool_limits(1)


def _run_one(config: SimConfig, seed: int, index: int, *, out_dir: str, fmt: BagFormatName) -> str:
    result = simulate_experiment(config, seed, index)
    return str(write_experiment(result, Path(out_dir), fmt))


def _reusable_runs(n_runs: int, out: Path, fmt: BagFormatName, seed: int, config: SimConfig
                   ) -> dict[int, Path]:
    """Runs of a finished campaign in ``out`` with the same seed, format and config (index -> bag);
    raises SimError, before anything is simulated, when ``out`` holds bags of another campaign."""
    names = {}
    for i in range(n_runs):
        rock, terrain = plan_run(config, i)
        names[i] = run_name(terrain, rock.name, i)
    present = {i for i, name in names.items() if bag_path(out, name, fmt).exists()}
    record = out / CAMPAIGN_FILE
    if not present and not record.exists():
        return {}
    try:
        prev = json.loads(record.read_text(encoding="utf-8"))
        same = (prev["seed"], prev["format"], prev["config_hash"]) == (seed, fmt, config_hash(config))
        listed = set(prev["runs"])
    except FileNotFoundError:
        raise SimError(f"{out}: holds simulated bags but no {CAMPAIGN_FILE} (an interrupted campaign?); "
                       "write the campaign to an empty folder or remove it") from None
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise SimError(f"{record}: not a campaign record ({err}); write the campaign to an empty folder "
                       "or remove it") from err
    if not same:
        raise SimError(f"{out}: holds another campaign (seed {prev['seed']}, format {prev['format']}, config "
                       f"{prev['config_hash']}); write this one (seed {seed}, format {fmt}, config "
                       f"{config_hash(config)}) to an empty folder or remove it")
    reuse = {}
    for i in sorted(present):
        bag = bag_path(out, names[i], fmt)
        if bag.name not in listed or not truth_path(out, names[i]).is_file():
            raise SimError(f"{bag}: exists but is not a finished run of the campaign in {out} (an "
                           "interrupted campaign?); remove it")
        reuse[i] = bag
    return reuse


def _campaign_record(config: SimConfig, seed: int, fmt: str, paths: list[Path]) -> str:
    hmap = campaign_height_map(config.terrain, seed)
    record = {
        "schema": TRUTH_SCHEMA.replace("truth", "campaign"),
        "seed": seed,
        "format": fmt,
        "n_runs": len(paths),
        "name_pattern": "sim_<terrain>_<rock>_run<NNN>",
        "runs": [p.name for p in paths],
        "config_hash": config_hash(config),
        "config": config_to_dict(config),
        "terrain_map": {
            "seed": seed,
            "size_m": hmap.size_m,
            "n": hmap.n,
            "features": [list(f) for f in hmap.features],
            "row_order": "bottom row first (row 0 at y = -size_m / 2), columns along x",
            "heights_0p1mm": np.rint(hmap.heights_m * 1e4).astype(int).tolist(),
        },
    }
    return truth_json(record)


def simulate_campaign(n_runs: int, out_dir: Path, fmt: BagFormatName = "ros2-mcap", seed: int = 0,
                      config: SimConfig | None = None, jobs: int = 1,
                      on_done: Callable[[int, Path], None] | None = None,
                      run_map: RunMap | None = None) -> list[Path]:
    """Simulate runs ``0 .. n_runs - 1`` and write them to ``out_dir`` as ``fmt`` bags.

    ``jobs`` worker processes (spawned, one BLAS thread each) share the runs, or ``run_map`` runs
    them (e.g. on a cluster; ``jobs`` unused); ``on_done(index, path)`` is called in the parent as
    each run finishes. Returns the bag paths in run order."""
    if n_runs < 1:
        raise SimError(f"'n_runs' must be at least 1; got {n_runs}")
    if fmt not in BAG_FORMATS:
        raise SimError(f"unknown bag format {fmt!r}; choose one of {', '.join(BAG_FORMATS)}")
    if jobs < 1:
        raise SimError(f"'jobs' must be at least 1; got {jobs}")
    cfg = SimConfig() if config is None else config
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = _reusable_runs(n_runs, out, fmt, seed, cfg)
    for i in sorted(paths):
        if on_done is not None:
            on_done(i, paths[i])
    todo = [i for i in range(n_runs) if i not in paths]
    if run_map is not None and todo:
        def finished(i: int, path: str) -> None:
            paths[i] = Path(path)
            if on_done is not None:
                on_done(i, paths[i])

        run_map(functools.partial(_run_one, cfg, seed, out_dir=str(out), fmt=fmt), todo, finished)
    elif jobs == 1 or len(todo) <= 1:
        for i in todo:
            paths[i] = Path(_run_one(cfg, seed, i, out_dir=str(out), fmt=fmt))
            if on_done is not None:
                on_done(i, paths[i])
    else:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(jobs, len(todo), os.cpu_count() or jobs), mp_context=ctx,
                                 initializer=_limit_threads) as pool:
            futures = {pool.submit(_run_one, cfg, seed, i, out_dir=str(out), fmt=fmt): i for i in todo}
            pending = set(futures)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in sorted(done, key=lambda f: futures[f]):
                    i = futures[fut]
                    try:
                        paths[i] = Path(fut.result())
                    except BrokenProcessPool as err:
                        raise SimError(f"run {i}: a simulation worker died ({err}); try --jobs 1 to see "
                                       "the error") from err
                    if on_done is not None:
                        on_done(i, paths[i])
    ordered = [paths[i] for i in range(n_runs)]
    remove_partial_bags(out)  # what workers that died mid-bag left (their runs were written again)
    write_text_atomic(out / CAMPAIGN_FILE, _campaign_record(cfg, seed, fmt, ordered))
    return ordered
