"""The simulate and demo use cases: MuJoCo campaigns written as real bags, and the built-in demo.

The demo is the main job on built-in data: simulate a campaign, ingest it through the same path as
field data, and summarise the store. Later stages (labels from the simulator's ground truth, model
fit, report) join it as their issues land.
"""

from __future__ import annotations

import csv
import functools
import hashlib
import json
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from workbench.app.config import IngestConfig
from workbench.app.faults import SkippedRun
from workbench.app.ingest import IngestResult, ingest
from workbench.app.label import import_labels
from workbench.app.model import ModelSetup, fit_model
from workbench.app.perception import PerceptionConfig
from workbench.app.report import make_report
from workbench.app.runloop import run_each
from workbench.core import SimError, load_config
from workbench.core.progress import task
from workbench.features import PushConfig
from workbench.sim import CAMPAIGN_FILE, BagFormatName, SimConfig, simulate_campaign, truth_path
from workbench.store import STORE_FILE, Store, write_json_atomic

__all__ = ["DemoResult", "load_sim_config", "run_demo", "simulate"]


def load_sim_config(path: Path | None) -> SimConfig:
    """The ``[sim]`` section of a TOML file (defaults when ``path`` is None)."""
    return load_config(SimConfig, path, section="sim")


def simulate(n_runs: int, out_dir: Path, fmt: BagFormatName, seed: int, config: SimConfig, jobs: int,
             on_done: Callable[[int, Path], None] | None = None, cluster: str | None = None) -> list[Path]:
    """Simulate ``n_runs`` experiments into ``out_dir`` (bags plus ``<bag>.truth.json`` sidecars);
    with ``cluster`` each run is a task of that Dask cluster (its workers write into ``out_dir``)."""
    with task("simulate", n_runs) as advance:
        def done(i: int, path: Path) -> None:
            if on_done is not None:
                on_done(i, path)
            advance(path.name)

        if cluster is None:
            return simulate_campaign(n_runs, out_dir, fmt, seed, config, jobs, on_done=done)
        out = Path(out_dir).absolute()  # the workers may run elsewhere
        return simulate_campaign(n_runs, out, fmt, seed, config, jobs, on_done=done,
                                 run_map=functools.partial(_on_cluster, cluster, out))


def _on_cluster(cluster: str, out_dir: Path, work: Callable[[int], str], indices: Sequence[int],
                done: Callable[[int, str], None]) -> None:
    """The campaign's runs as tasks of ``cluster`` (:func:`~workbench.app.runloop.run_each`)."""
    order = iter(indices)
    run_each(indices, work, on_result=lambda path: done(next(order), path), cluster=cluster, shared=out_dir)


@dataclass
class DemoResult:
    """What the demo made and how long each stage took (seconds)."""

    out_dir: Path
    bags: list[Path]
    store: Path
    ingest_results: list[IngestResult]
    stage_s: dict[str, float] = field(default_factory=dict)
    summary: list[dict[str, object]] = field(default_factory=list)
    model: Path | None = None
    metrics: dict[str, Any] = field(default_factory=dict)
    n_labelled: int = 0
    report: Path | None = None
    skipped: tuple[SkippedRun, ...] = ()
    fit_warnings: tuple[str, ...] = ()
    """Why the fit's numbers may mean little (few runs per feature, ...), as ``workbench fit`` says."""


def write_truth_labels(results: list[IngestResult], out: Path) -> int:
    """A label CSV (run_id, terrain, rock, outcome) from the truth sidecars of simulated runs.

    Imported with ``workbench label import``, the same path a person's labels take. Runs without
    a sidecar are left out; returns the number of rows written."""
    rows = []
    for res in results:
        if res.run_id is None:
            continue
        sidecar = truth_path(res.path.parent, res.path.name.split(".")[0])
        if not sidecar.is_file():
            continue
        truth = json.loads(sidecar.read_text())
        rows.append((res.run_id, truth["terrain"], truth["rock"], "moved" if truth["moved"] else "not_moved"))
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(["run_id", "terrain", "rock", "outcome"])
        writer.writerows(rows)
    return len(rows)


def _remove_old_demo(bags_dir: Path, store_dir: Path) -> None:
    """Delete a previous demo's bags and store, refusing folders that are not what a demo writes."""
    if bags_dir.exists() and any(bags_dir.iterdir()) and not (bags_dir / CAMPAIGN_FILE).is_file():
        raise SimError(f"{bags_dir}: not a simulated campaign (no {CAMPAIGN_FILE}); not removing it")
    if store_dir.exists() and any(store_dir.iterdir()) and not (store_dir / STORE_FILE).is_file():
        raise SimError(f"{store_dir}: not a workbench store (no {STORE_FILE}); not removing it")
    for folder in (bags_dir, store_dir):
        if folder.exists():
            shutil.rmtree(folder)


DEMO_STATE_FILE = "demo-state.json"
"""What the last demo fitted and rendered from (input fingerprints, metrics), beside its outputs."""


def _demo_inputs(store_dir: Path, n_runs: int, seed: int) -> dict[str, str]:
    """Fingerprints of everything the fit and the report are made from: the store's committed tables,
    the current labels, the configs in force and the package version."""
    from workbench import __version__
    from workbench.app.label import export_labels
    from workbench.core import config_hash

    labels, _ = export_labels(store_dir, "csv")
    return {"store": Store.open(store_dir, readonly=True).fingerprint(),
            "labels": hashlib.blake2b(labels.encode(), digest_size=16).hexdigest(),
            "model_setup": config_hash(ModelSetup()),
            "campaign": f"{n_runs}:{seed}:{config_hash(SimConfig())}", "version": __version__}


def _read_demo_state(out_dir: Path) -> dict[str, Any]:
    try:
        state = json.loads((out_dir / DEMO_STATE_FILE).read_text())
    except (OSError, ValueError):
        return {}
    return state if isinstance(state, dict) else {}


def _file_hash(path: Path) -> str | None:
    try:
        return hashlib.blake2b(path.read_bytes(), digest_size=16).hexdigest()
    except OSError:
        return None


def run_demo(n_runs: int, out_dir: Path, *, seed: int = 0, jobs: int = 2, fresh: bool = False,
             on_stage: Callable[[str], None] | None = None,
             on_done: Callable[[int, Path], None] | None = None,
             on_result: Callable[[IngestResult], None] | None = None) -> DemoResult:
    """Simulate ``n_runs`` experiments to ``out_dir/bags``, ingest them into ``out_dir/store``
    (perception features and push events included), import the simulator's ground truth as labels,
    fit the model to ``out_dir/model.pkl`` and render ``out_dir/report.html`` and ``report.pdf``.

    A folder holding the same campaign is reused (nothing is simulated or ingested again); with
    ``fresh`` a previous demo's bags and store are deleted first (needed when the campaign differs,
    e.g. after an upgrade changed the simulator's config). The fit and the report are made again only
    when what they are made from changed (``demo-state.json`` records its fingerprints), so a second
    demo on the same folder takes seconds. ``on_stage`` hears each stage as it starts, ``on_done``
    each simulated bag and ``on_result`` each ingested bag as it finishes."""
    say = on_stage or (lambda _s: None)
    stage_s: dict[str, float] = {}
    bags_dir, store_dir = out_dir / "bags", out_dir / "store"
    if fresh:
        say(f"removing the previous demo's bags and store in {out_dir}")
        _remove_old_demo(bags_dir, store_dir)
    t = time.perf_counter()
    say(f"simulating {n_runs} pushing experiments into {bags_dir}")
    try:
        bags = simulate(n_runs, bags_dir, "ros2-mcap", seed, SimConfig(), jobs, on_done=on_done)
    except SimError as err:
        if "another campaign" not in str(err):
            raise
        raise SimError(f"{err} (workbench demo --fresh replaces an old demo)") from err
    stage_s["simulate"] = time.perf_counter() - t
    t = time.perf_counter()
    say(f"ingesting {len(bags)} bags into {store_dir}")
    results = ingest(bags, store_dir, IngestConfig(), jobs=jobs, perception=PerceptionConfig(),
                     push=PushConfig(), on_result=on_result)
    stage_s["ingest"] = time.perf_counter() - t
    t = time.perf_counter()
    labels_csv = out_dir / "truth_labels.csv"
    say(f"importing the simulator's ground truth as run labels ({labels_csv})")
    n_labelled = write_truth_labels(results, labels_csv)
    import_labels(store_dir, labels_csv, author="workbench-sim")
    stage_s["label"] = time.perf_counter() - t
    t = time.perf_counter()
    model_path = out_dir / "model.pkl"
    state = _read_demo_state(out_dir)
    inputs = _demo_inputs(store_dir, n_runs, seed)
    if state.get("fit_inputs") == inputs and state.get("model") == _file_hash(model_path):
        say(f"the model in {model_path} was fitted from these very runs and labels: kept")
        metrics: dict[str, Any] = state.get("metrics", {})
        fit_warnings: list[str] = list(state.get("fit_warnings", []))
    else:
        say(f"fitting the pushability model into {model_path}")
        fit = fit_model(store_dir, ModelSetup(), model_path)
        metrics, fit_warnings = fit.evaluation.as_dict(), list(fit.warnings)
        state = {"fit_inputs": inputs, "model": _file_hash(model_path), "metrics": metrics,
                 "fit_warnings": fit_warnings}
        write_json_atomic(out_dir / DEMO_STATE_FILE, state)
    stage_s["fit"] = time.perf_counter() - t
    t = time.perf_counter()
    report_inputs = {**inputs, "model": state["model"]}
    report_file = out_dir / "report.html"
    if (state.get("report_inputs") == report_inputs and report_file.is_file()
            and (out_dir / "report.pdf").is_file()):
        say(f"the report in {out_dir} is of these very runs, labels and model: kept")
        skipped = tuple(SkippedRun(**s) for s in state.get("skipped", []))
    else:
        say(f"rendering the report into {out_dir}")
        report = make_report(store_dir, out_dir, model_path=model_path, fmt="both")
        report_file, skipped = report.files.main, report.skipped
        write_json_atomic(out_dir / DEMO_STATE_FILE, {**state, "report_inputs": report_inputs,
                                                      "skipped": [s.as_dict() for s in skipped]})
    stage_s["report"] = time.perf_counter() - t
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
    return DemoResult(out_dir, bags, store_dir, results, stage_s, summary, model_path, metrics, n_labelled,
                      report_file, skipped, tuple(fit_warnings))
